"""Numbers with honest intervals: block-bootstrap estimates, fits, Lode parameter and tensor angles
(:mod:`~granel.statistics.intervals`), and steady flow detected from a run (:mod:`~granel.statistics.steady`)."""
