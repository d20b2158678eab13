"""The study of Rycroft, Kamrin & Bazant (2009), reproduced with granel's library.

Everything that belongs to that one study lives here, and nothing in the rest of granel imports it:

* :mod:`~granel.study.published` — the study's published values (what every verdict compares with);
* :mod:`~granel.study.postulates` — its tests of continuum postulates, as estimates with intervals;
* :mod:`~granel.study.analysis` — every number of a reproduction (``numbers.json``), from the fields;
* :mod:`~granel.study.figures` — its figures; :mod:`~granel.study.report` — the report;
* :mod:`~granel.study.stages` — cached, resumable stages; :mod:`~granel.study.reproduce` — the plans
  of its flows and ``granel reproduce`` end to end; :mod:`~granel.study.cli` — its commands.
"""
