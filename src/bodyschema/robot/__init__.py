"""bodyschema on the robot's own middleware, YARP: recordings played to ports, the model live on them.

* :mod:`.ports`: the bindings (the optional extra ``bodyschema[yarp]``, ``make yarp``), the name
  server, connections, and :class:`LocalServer`, a private name server for tests and trials;
* :mod:`.play`: ``bodyschema play``, a recording's streams on ports with their recorded timing and
  envelopes, as ``yarpdataplayer`` does;
* :mod:`.live`: ``bodyschema live``, the forward model on the arms' and the skin's ports, its
  predictions on ``/bodyschema/prediction:o``.

Everything here needs YARP; without it :class:`RobotError` names ``make yarp``.
"""

from __future__ import annotations

from bodyschema.robot.live import DEFAULT_INPUTS, LiveReport, live, prediction_fields
from bodyschema.robot.play import STREAMS, PlayReport, play, redump, streams_of
from bodyschema.robot.ports import (
    INSTALL_HINT,
    Dumpers,
    LocalServer,
    RobotError,
    connect,
    network,
    tool,
    yarp_module,
)

__all__ = [
    "DEFAULT_INPUTS",
    "INSTALL_HINT",
    "STREAMS",
    "Dumpers",
    "LiveReport",
    "LocalServer",
    "PlayReport",
    "RobotError",
    "connect",
    "live",
    "network",
    "play",
    "prediction_fields",
    "redump",
    "streams_of",
    "tool",
    "yarp_module",
]
