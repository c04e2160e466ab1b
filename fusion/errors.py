"""Errors of the fusion core: bad input named precisely."""

from __future__ import annotations


class FusionInputError(ValueError):
    """An argument to the fusion core has the wrong shape, type or value."""
