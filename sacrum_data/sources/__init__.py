"""Readers for raw recordings: one module per kind of source."""
