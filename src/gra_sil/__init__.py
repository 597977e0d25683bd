"""gra-sil application layer: the CLI, the bringup supervisor, the monolithic loop, sweeps."""

from gra_contract.version import software_version

__version__ = software_version()
