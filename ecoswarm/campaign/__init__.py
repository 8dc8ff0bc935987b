"""Campaigns: many planned and flown missions as one study, on Dask (issue 14)."""
