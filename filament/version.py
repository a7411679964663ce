"""The package's version (also in pyproject.toml; tests/test_packaging.py checks they agree)."""
__version__ = "0.1.0"
