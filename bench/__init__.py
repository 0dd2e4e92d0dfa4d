"""Benchmarks: seeded random missions, the paper's Table I against the exact optimum, scaling."""
