"""gra-sil application layer: the CLI, the bringup supervisor, the monolithic loop, sweeps."""

from __future__ import annotations


def __getattr__(name: str) -> str:
    # Looked up on first use: importlib.metadata costs ~30 ms at every start-up otherwise, and
    # the console entry point must install its Ctrl-C handling as early as it can.
    if name == "__version__":
        from gra_contract.version import software_version

        return software_version()
    raise AttributeError(f"module 'gra_sil' has no attribute {name!r}")
