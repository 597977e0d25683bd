"""gra-sil application layer: command-line interface, scenarios and the monolithic loop."""

__version__ = "0.1.0"
