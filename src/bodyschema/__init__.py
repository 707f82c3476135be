"""bodyschema: an iCub body schema learnt from self-touch.

A reproduction and extension of Metohajrová (2016), *Biologically inspired predictive model of
proprioceptive body representations*: both arms' joint angles and an action, population coded, go into a
multilayer perceptron that predicts the next joint state and touch on 42 skin regions.

Stages, in the one direction that data flows (no stage imports a later one):
``body`` -> ``yarp`` -> ``sim`` -> ``dataset`` -> ``coding`` -> ``model`` -> ``evaluate`` -> ``sweep`` ->
``cli``.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from bodyschema.errors import BodyschemaError

try:
    __version__ = version("bodyschema")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["BodyschemaError", "__version__"]
