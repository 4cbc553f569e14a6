"""The version of morphquad (ground floor: imports nothing, so any module may read it)."""

__version__ = "0.1.0"
