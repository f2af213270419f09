"""Benchmarks behind the speed and load figures; run from the repository root as
``python -m bench.<name>``."""
