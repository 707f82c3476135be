"""A true body that differs from the model: a seeded perturbation of both arms' kinematics.

A real robot's kinematics differ from its nominal model (assembly, link lengths, encoder offsets). The
simulator can be given such a body (``simulate --body-error SPEC --body-seed N``): MuJoCo's world is then
the true body, while the recording holds what the robot's own sensors report. Three kinds of error, per
arm, each drawn uniformly in ``[-size, +size]``:

- ``offsets`` (deg): an offset ``dθ_j`` on each of the 7 arm joints. The encoders report angles in the
  nominal model's convention; the true joint angle is ``θ_true = θ_enc + dθ``. The dumps hold ``θ_enc``.
- ``lengths`` (mm): each moving link's offset from its parent (MuJoCo's ``body_pos``, ``t_b``, in the
  parent's frame) lengthened along itself by ``dl``: ``t_b <- t_b (1 + dl / |t_b|)``. Links less than
  1 mm from their parent's origin keep their offset (the length draw is still made).
- ``angles`` (deg): each moving link's frame turned in its parent's by ``dφ`` about an axis ``u`` drawn
  uniformly on the sphere: ``Q_b <- Rot(u, dφ) Q_b`` (``body_quat`` as a rotation).

The moving links are an arm's :data:`.model.ARM_LINKS` (``shoulder_1`` to ``hand``, as the compiled
model has them, fixed children fused into their parent): the first, ``shoulder_1``, places the whole
arm on the torso. Every draw is made whatever the sizes, from ``SeedSequence([seed, 0xB0D7])`` in a
fixed order (per arm, left first: 7 offsets; then per link: its length, its axis, its angle), so that
``offsets`` alone draws the same offsets as the default spec with the same seed.

``SPEC``: ``default`` (offsets ±2°, lengths ±5 mm, angles ±1°), ``none``, or comma-separated
``KIND[=SIZE]`` items (``offsets``, ``lengths``, ``angles``; a kind without a size takes its default,
a kind not named is 0): ``offsets`` perturbs the joint offsets alone; ``lengths=3,angles=0.5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from bodyschema.sim.errors import SimError

#: Default sizes: offsets (deg), lengths (mm), angles (deg).
DEFAULTS = {"offsets": 2.0, "lengths": 5.0, "angles": 1.0}
#: Units of the sizes, for messages and the manifest.
UNITS = {"offsets": "deg", "lengths": "mm", "angles": "deg"}
#: Links nearer their parent's origin than this (m) keep their offset under ``lengths``.
MIN_LINK_M = 0.001
#: The second word of the draws' seed sequence, so that a body seed does not replay a trajectory's draws.
SEED_TAG = 0xB0D7


@dataclass(frozen=True)
class BodyError:
    """A body perturbation's sizes (offsets and angles in deg, lengths in mm) and its seed; hashable, so
    that a process builds each perturbed model once."""

    offsets: float = 0.0
    lengths: float = 0.0
    angles: float = 0.0
    seed: int = 0

    @property
    def is_nominal(self) -> bool:
        """Whether every size is 0 (the nominal body)."""
        return self.offsets == self.lengths == self.angles == 0.0

    def sizes(self) -> dict[str, float]:
        return {"offsets": self.offsets, "lengths": self.lengths, "angles": self.angles}


def parse_spec(text: str, seed: int) -> BodyError:
    """The :class:`BodyError` of a ``--body-error`` SPEC (module docstring) and a body ``seed``; a bad
    item is a :class:`SimError` naming it and what was expected."""
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise SimError(f"--body-seed: expected an integer >= 0, got {seed!r}")
    spec = str(text).strip()
    if spec == "default":
        return BodyError(**DEFAULTS, seed=seed)
    if spec == "none":
        return BodyError(seed=seed)
    sizes: dict[str, float] = {}
    for item in spec.split(","):
        kind, sep, value = (s.strip() for s in item.partition("="))
        if kind not in DEFAULTS:
            raise SimError(
                f"--body-error {text!r}: {item.strip()!r}: expected 'default', 'none' or items KIND[=SIZE] "
                f"with KIND one of {list(DEFAULTS)}"
            )
        if kind in sizes:
            raise SimError(f"--body-error {text!r}: {kind!r} given twice")
        try:
            size = float(value) if sep else DEFAULTS[kind]
        except ValueError:
            size = math.nan
        if not (math.isfinite(size) and size >= 0):
            raise SimError(f"--body-error {text!r}: {item.strip()!r}: expected a size >= 0 in {UNITS[kind]}")
        sizes[kind] = size
    return BodyError(**sizes, seed=seed)


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """``Rot(u, φ) = I + sin φ [u]x + (1 - cos φ) [u]x²`` for a unit axis ``u`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1.0 - math.cos(angle_rad)) * (k @ k)


def draw(error: BodyError, links: dict[str, list[str]]) -> dict[str, Any]:
    """The drawn body (the ground truth): per arm its joint offsets (deg, 7), and per link of
    ``links[arm]`` (body names, in chain order) its length change (mm) and its turn (axis, unit; angle,
    deg). Every draw is made whatever the sizes (module docstring)."""
    rng = np.random.default_rng(np.random.SeedSequence([error.seed, SEED_TAG]))
    out: dict[str, Any] = {"sizes": error.sizes(), "units": UNITS, "seed": error.seed, "arms": {}}
    for arm, names in links.items():
        offsets = rng.uniform(-1.0, 1.0, 7) * error.offsets
        rows = []
        for name in names:
            dl = float(rng.uniform(-1.0, 1.0)) * error.lengths
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            phi = float(rng.uniform(-1.0, 1.0)) * error.angles
            rows.append({"link": name, "length_mm": dl, "axis": u.tolist(), "angle_deg": phi})
        out["arms"][arm] = {"offsets_deg": offsets.tolist(), "links": rows}
    return out


def apply(model: Any, body_id: dict[str, int], truth: dict[str, Any]) -> dict[str, np.ndarray]:
    """Perturb the compiled MuJoCo ``model`` in place by a drawn body ``truth`` (:func:`draw`): each link's
    ``body_pos`` and ``body_quat`` (module docstring). Returns the joint offsets (rad) per arm, which the
    simulator adds to every encoder angle it sets."""
    import mujoco

    for arm in truth["arms"].values():
        for row in arm["links"]:
            b = body_id[row["link"]]
            t = model.body_pos[b].copy()
            if np.linalg.norm(t) >= MIN_LINK_M:
                model.body_pos[b] = t * (1.0 + row["length_mm"] / 1000.0 / np.linalg.norm(t))
            q_mat = np.empty(9)
            mujoco.mju_quat2Mat(q_mat, model.body_quat[b])
            turned = _rotation(np.asarray(row["axis"]), math.radians(row["angle_deg"])) @ q_mat.reshape(3, 3)
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, turned.ravel())
            model.body_quat[b] = quat
    return {a: np.deg2rad(np.asarray(arm["offsets_deg"])) for a, arm in truth["arms"].items()}
