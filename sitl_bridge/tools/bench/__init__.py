"""Benchmarks behind ``swarmsearch bench ...``: plain functions returning JSON-ready dicts."""
