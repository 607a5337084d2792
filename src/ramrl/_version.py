"""The package version (one place; ``ramrl.__version__`` and ``ramrl --version`` read it)."""

__version__ = "0.1.0"
