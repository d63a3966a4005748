"""Benchmarks that print figures; run them with ``alliance bench <name>``."""
