"""Reading and writing: mesh loaders and their checks, sources, downloads, the Parquet store."""
