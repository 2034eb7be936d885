"""The curation stages (ingest, split, filter, unwrap, score, select) and their runner."""
