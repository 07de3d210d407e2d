"""The package version, in one place (pyproject.toml reads it; every record of a run or model names it)."""

__version__ = "0.1.0"
