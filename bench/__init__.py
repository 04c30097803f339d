"""Benchmarks with side-by-side baselines (run: ``python -m bench``)."""
