"""albedo-cosim co-simulation side: FMU build, (later) master, scenarios, MCAP logging, CLI."""

from fmus import __version__

__all__ = ["__version__"]
