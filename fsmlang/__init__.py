"""fsmlang: swarm-robot controllers as data."""

__version__ = "0.1.0"
