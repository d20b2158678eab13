"""Benchmarks: scripts that print their figures (python benchmarks/bench_NAME.py); importable as a package for the tests that reuse their synthetic data."""
