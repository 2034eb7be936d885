"""Package data: ``manifest.csv`` (metadata of the public meshes that ``artuv-bench download`` fetches)."""
