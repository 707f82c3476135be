"""The simulator's error type."""

from __future__ import annotations

from bodyschema.errors import BodyschemaError


class SimError(BodyschemaError):
    """The double-touch simulator could not build its model, plan, render or write a run."""
