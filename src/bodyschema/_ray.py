"""Ray, the optional distributed engine (``pip install 'bodyschema[ray]'``): imported lazily, only by
``simulate --ray`` (:mod:`bodyschema.sim.cluster`) and ``sweep`` (:mod:`bodyschema.sweep`)."""

from __future__ import annotations

from typing import Any

from bodyschema.errors import BodyschemaError

#: The extra that brings Ray, as the user types it.
EXTRA = "pip install 'bodyschema[ray]'"


def require(error: type[BodyschemaError], what: str) -> Any:
    """The ``ray`` module; without it ``error`` with one line naming the extra."""
    try:
        import ray
    except ImportError:
        raise error(f"{what} needs Ray, which is not installed; install the extra: {EXTRA}") from None
    return ray


def connect(ray: Any, address: str | None, error: type[BodyschemaError]) -> bool:
    """Join the Ray cluster at ``address`` (``"auto"``: the one this node belongs to, as ``ray.init``
    takes it), or start an embedded local Ray when None. A Ray already initialised in this process is
    used as it is. Returns whether this call started it (the caller then shuts it down)."""
    if ray.is_initialized():
        return False
    # the driver's package is found by the workers started here; a cluster's nodes need it installed
    kw: dict[str, Any] = {"log_to_driver": False, "include_dashboard": False, "logging_level": "ERROR"}
    try:
        if address is None:
            ray.init(**kw)
        else:
            ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = "an embedded local Ray" if address is None else f"the Ray cluster at {address!r}"
        raise error(f"could not start {where}: {exc}") from exc
    return True
