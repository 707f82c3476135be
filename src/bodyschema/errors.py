"""The root of bodyschema's error hierarchy.

Each stage has its own subclass (``BodyError``, ``YarpError``, ``SimError``, ``DatasetError``,
``CodingError``, ``ModelError``, ``EvaluateError``, ``SweepError``), so that callers can catch one
stage's failures or all of them with :class:`BodyschemaError`.
"""

from __future__ import annotations


class BodyschemaError(Exception):
    """Base class of every error raised on purpose by bodyschema."""
