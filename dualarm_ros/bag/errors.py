"""The bag package's exception: every failure to create, write, read or repair a bag."""

from __future__ import annotations


class BagError(RuntimeError):
    """A bag could not be created, written or repaired; the message names path and reason."""
