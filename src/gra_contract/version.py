"""The software version recorded in every bag, from the installed distribution's metadata."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

DISTRIBUTION = "gra-sil"


def software_version() -> str:
    """The installed ``gra-sil`` version (``pyproject.toml`` is its only source)."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown (not installed)"
