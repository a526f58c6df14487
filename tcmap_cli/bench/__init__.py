"""Benchmarks and synthetic ground-truth sequences."""
