"""Data: the synthetic corpus, the release archive, ingest, feature extraction, training windows and splits."""
