"""The calibration's error type."""

from __future__ import annotations

from bodyschema.errors import BodyschemaError


class CalibrateError(BodyschemaError):
    """A self-touch calibration could not read its touches, fit its parameters or write its outputs."""
