"""The study of Rycroft, Kamrin & Bazant (2009), reproduced with granel's library.

Everything that belongs to that one study lives here, and nothing in the rest of granel imports it:

* :mod:`~granel.study.published` — the study's published values (what every verdict compares with);
* :mod:`~granel.study.plans` — its three flows and the plan of a reproduction at each size;
* :mod:`~granel.study.postulates` — its tests of continuum postulates, as estimates with intervals;
* :mod:`~granel.study.analysis` — every number of a reproduction (``numbers.json``), from the fields,
  with :mod:`~granel.study.readings` (the coaxiality readings), :mod:`~granel.study.boundaries` (the
  wall test), :mod:`~granel.study.windows` and :mod:`~granel.study.records`;
* :mod:`~granel.study.figures` — its plots, :mod:`~granel.study.maps` — its maps of the packing,
  :mod:`~granel.study.drawing` — all drawn from the stored
  products; :mod:`~granel.study.verdicts` (with :mod:`~granel.study.reasons`) — the numbers table and
  the verdicts; :mod:`~granel.study.report` — the report;
* :mod:`~granel.study.stages` — cached, resumable stages, :mod:`~granel.study.steps` (and
  :mod:`~granel.study.element_steps`, :mod:`~granel.study.simulation_stage`) — what each computes,
  :mod:`~granel.study.pipeline` — the one chain of stages that :mod:`~granel.study.reproduce`
  (``granel reproduce``: the three flows simulated) and :mod:`~granel.study.on_run` (``granel study``: a
  run file) run; :mod:`~granel.study.cli` — their commands.
"""
