"""The toolkit's version: the one source (``pyproject.toml`` reads it; artifacts and ``--version`` print it)."""

__version__ = "0.2.0"
