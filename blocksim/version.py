"""The package version, in a module of its own so that every stage can name it without importing
the package (whose ``__init__`` imports the stages)."""

__version__ = "0.1.0"
