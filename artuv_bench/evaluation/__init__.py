"""Running a method on a benchmark: the benchmarks, the method catalog, the worker and its sandbox, seam providers, the common packer, results with provenance."""
