"""granel's test suite (a package, so that its helpers are imported as tests.helpers, never through sys.path)."""
