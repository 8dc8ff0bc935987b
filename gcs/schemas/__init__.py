"""Pydantic input (``*In``) and output (``*Out``) schemas of the HTTP API."""
