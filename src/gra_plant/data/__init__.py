"""Packaged aircraft configuration data."""
