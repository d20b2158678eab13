"""Simulating a scenario: the driver (:mod:`~granel.simulation.driver`: phases, schedule, checkpoints,
progress) and the engines behind one protocol (:mod:`~granel.simulation.engines`)."""
