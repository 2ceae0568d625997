"""drake_polish: learned force-feedback polishing skills as a Drake systems diagram."""

__version__ = "0.1.0"
