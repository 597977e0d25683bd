"""The error of the bag layer."""

from __future__ import annotations


class BagError(ValueError):
    """A bag cannot be written or read as asked (bad file, missing topics, bad arguments)."""
