"""Benchmarks that regenerate published results, run on demand through the CLI."""
