"""artuv-bench: curation and benchmarks for UV unwrapping."""
__version__ = "0.1.0"
