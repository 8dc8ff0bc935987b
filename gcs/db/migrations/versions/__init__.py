"""One module per revision: 0001 the baseline (gcs.db.baseline), then one change each."""
