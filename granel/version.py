"""granel's release number, in a module of its own so that code needing it (the code digests of
:mod:`granel.code_version`) imports it without the package's ``__init__``, which imports the whole API."""

__version__ = "0.1.0"
