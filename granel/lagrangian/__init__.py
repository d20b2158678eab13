"""Following elements in time: tracers advected with the measured velocity
(:mod:`~granel.lagrangian.tracers`), and the deformation gradient, polar decomposition and Hencky strain
(:mod:`~granel.lagrangian.strain`)."""
