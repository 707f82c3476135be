"""The iCub skin taxel by taxel: where each taxel of the hands and forearms is on its link.

Sources. The positions are the iCub's own skin software's (skinGui ``positions`` files), kept as
package data in ``bodyschema/data/skin/`` with their provenance (repository, path, commit) in each
file's header: robotology/icub-main ``app/skinGui/conf/positions/{left,right}_forearm_V2.txt``
(the iCub v2 forearm, 24 modules of 10 taxels) and ``{left,right}_hand_V2_1.txt`` (the palm's 48
taxels). A file has one row per taxel id from 0, ``x y z nx ny nz`` (m, unit normal) in the link's iKin
DH frame (the URDF's ``*_forearm_dh_frame``, ``*_hand_dh_frame``), after optional header lines
(``name``, ``frameName``, ``spatial_sampling``, ``taxel2Repr ( ... )``, ``[calibration]``). An all-zero
row has no taxel: the thermal pads (module slots 6 and 10), absent modules, and positions that were
never published. Every taxel here has a ``source``:

* ``measured``: its own row of the file.
* ``derived`` (forearm): in the V2 forearm files only 148 of the 240 taxels have their own row; the
  others repeat their module's centre taxel (the slot that ``taxel2Repr`` names, slot 3). Every module
  is the same triangle of 10 taxels, so a missing taxel is placed from a template of the triangle:

  - each module's frame is the URDF's ``*_forearm_skin_N`` link (origin the module centre, z the
    outward normal); in it, the module's measured taxels are the template turned about z by an angle
    ``theta_m`` (the modules are mounted at different multiples of 60 deg);
  - the template ``T_s`` (slot s, module frame, m) is the mean of the complete modules' taxels (all ten
    measured), each first turned to the first complete module by the 2-D Procrustes angle
    ``theta = atan2(sum(x_i y'_i - y_i x'_i), sum(x_i x'_i + y_i y'_i))`` (the rotation about z that
    best maps the points ``(x, y)`` onto ``(x', y')`` in least squares);
  - the modules near the wrist (17-29) are mounted mirrored: their slots run the other way round. Each
    module's chirality is the one whose fit (below) has the smaller in-plane RMS error, when it is
    :data:`CHIRALITY_RATIO` times smaller than the other's; where the measured taxels cannot tell (two
    of them), the nearest decided module's; a mirrored template is ``T_s`` with y negated;
  - each module's ``theta_m`` is that angle from its measured taxels to the template's same slots;
  - a derived taxel is ``o_m + R_m Rz(theta_m) T_s`` (``o_m``, ``R_m``: the module frame in the link
    frame), its normal the frame's z axis. :func:`placement_residuals` gives the fit's error on the
    measured taxels.
* ``modelled`` (forearm modules 21 and 26): Table B.1 names two modules that the v2 forearm lacks; as
  the simulator places them (:mod:`.model`: at modules 29 and 24, two rows toward the elbow), their
  taxels are those modules' template placement, moved with them.
* ``modelled`` (fingertips): the hand files give zeros for all five fingertips, whose positions were
  never published. Each fingertip's 12 taxels are placed on the simulator's fingertip pad, the cap of
  its distal capsule (:mod:`.hand`, radius ``FINGER_RADIUS``): at equal areas of the hemisphere facing
  the finger's distal direction ``u``, taxel k at height ``z_k = 1 - (k + 1/2) / 12`` along ``u`` and
  azimuth ``k * 137.5 deg`` (a Fibonacci spiral) from the palm-side direction, on the cap's sphere. They
  move with the finger joints, so they are given per hand posture.

Link frames. The simulator reports skin in the MuJoCo body frames of ``{l,r}_forearm`` and
``{l,r}_hand`` (the URDF links): a DH-frame row ``p`` becomes ``o + R p`` with the DH frame's pose
``(o, R)`` in the link.

Pitch. A part's taxel pitch is the median distance from each taxel to its nearest neighbour (m).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from bodyschema import body
from bodyschema.sim import hand
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import (
    _SYNTHETIC_MODULES,
    ARM_PREFIX,
    ARMS,
    DEFAULT_MODEL,
    _fixed_child_poses,
    _modules,
    _urdf_root,
    palm_sign,
)

#: Rows (taxel ids) of a positions file: the forearm patch's 32 modules and the hand patch's 16, of 12.
FILE_ROWS = {"forearm": 384, "hand": 192}
#: Package data file of each (arm, part).
FILES = {
    (arm, part): f"{arm}_{'forearm_V2' if part == 'forearm' else 'hand_V2_1'}.txt"
    for arm in ARMS
    for part in ("forearm", "hand")
}
#: The module slot of the centre taxel (``taxel2Repr`` of the V2 forearm files), and the thermal pads.
CENTRE_SLOT = 3
THERMAL_SLOTS = (6, 10)
#: Taxels per fingertip (ids 12 f .. 12 f + 11 for finger f of :data:`.hand.FINGER_ORDER`).
FINGERTIP_TAXELS = 12
#: The azimuth step (rad) of the fingertip spiral: the golden angle.
GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
#: Largest in-plane error (m) of a module fit on one of its measured taxels before it is refused (the
#: modules bent most over the forearm, such as 19, reach 3.9 mm).
MAX_PLACEMENT_ERROR = 0.004
SOURCES = ("measured", "derived", "modelled")


@dataclass(frozen=True)
class PositionsFile:
    """A parsed skinGui positions file: ``rows`` (n, 6), x y z (m) and the normal, DH frame; ``repr``:
    the ``taxel2Repr`` list when the file has one (the id that represents each taxel, -1 none);
    ``provenance``: the repository, path and commit of the header, when given."""

    path: str
    rows: np.ndarray
    repr: tuple[int, ...] | None
    provenance: dict[str, str]


def read_positions(path: str | Path, rows: int | None = None) -> PositionsFile:
    """Read a skinGui positions file; ``rows``: the taxel count the skin part has (an error if the file
    has another). Lines starting with ``#`` are comments (``# key: value`` gives provenance)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise SimError(f"{p}: cannot read the taxel positions: {exc.strerror}") from exc
    data: list[list[float]] = []
    t2r: tuple[int, ...] | None = None
    prov: dict[str, str] = {}
    for n, line in enumerate(text.splitlines(), 1):
        s = line.split()
        if not s:
            continue
        if s[0].startswith("#"):
            key, sep, value = line.lstrip("# ").partition(":")
            if sep and key.strip() in ("repository", "path", "commit"):
                prov[key.strip()] = value.strip()
            continue
        if s[0] == "taxel2Repr":
            if len(s) < 3 or s[1] != "(" or s[-1] != ")":
                raise SimError(f"{p}:{n}: expected 'taxel2Repr ( id id ... )'")
            try:
                t2r = tuple(int(v) for v in s[2:-1])
            except ValueError as exc:
                raise SimError(f"{p}:{n}: taxel2Repr: expected integer ids ({exc})") from exc
            continue
        if s[0] in ("name", "frameName", "spatial_sampling") or s[0].startswith("["):
            continue
        try:
            vals = [float(v) for v in s]
        except ValueError:
            raise SimError(
                f"{p}:{n}: expected 6 numbers (x y z nx ny nz), got {line.strip()[:60]!r}"
            ) from None
        if len(vals) != 6 or not np.all(np.isfinite(vals)):
            raise SimError(f"{p}:{n}: expected 6 finite numbers (x y z nx ny nz), got {len(vals)}")
        data.append(vals)
    arr = np.array(data, dtype=float).reshape(-1, 6)
    if rows is not None and len(arr) != rows:
        raise SimError(f"{p}: {len(arr)} taxel rows, but the skin part has {rows} taxel ids")
    if t2r is not None and len(t2r) != len(arr):
        raise SimError(f"{p}: taxel2Repr lists {len(t2r)} ids for {len(arr)} taxel rows")
    return PositionsFile(str(p), arr, t2r, prov)


def data_file(arm: str, part: str) -> Path:
    """The package's positions file of ``arm``'s ``part`` (``"forearm"`` or ``"hand"``)."""
    return Path(str(resources.files("bodyschema") / "data" / "skin" / FILES[(arm, part)]))


@functools.cache
def _published(arm: str, part: str) -> PositionsFile:
    return read_positions(data_file(arm, part), FILE_ROWS[part])


def provenance() -> dict[str, dict[str, str]]:
    """Repository, path and commit of each package positions file, by file name."""
    return {FILES[k]: _published(*k).provenance for k in FILES}


@dataclass(frozen=True)
class TaxelSet:
    """The taxels of one skin part, in its link frame: ids, positions ``pos`` (n, 3, m), unit
    ``normal`` (n, 3), ``source`` per taxel (one of :data:`SOURCES`), ``link`` (the MuJoCo body), and
    each taxel's receptive ``radius`` (m): the pitch of its group (forearm, palm or fingertips), the
    distance at which a neighbouring taxel takes over, so that a contact anywhere between taxels is
    felt by the nearest ones, each in proportion to its nearness."""

    arm: str
    skin_part: body.SkinPart
    link: str
    ids: np.ndarray
    pos: np.ndarray
    normal: np.ndarray
    source: tuple[str, ...]
    radius: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    @functools.cached_property
    def inv_radius(self) -> np.ndarray:
        """``1 / radius`` (1/m), per taxel."""
        return 1.0 / self.radius

    @functools.cached_property
    def regions(self) -> np.ndarray:
        """The region (Table B.1 number, 0: none) of each taxel."""
        return body.region_numbers(int(self.skin_part), self.ids)

    @property
    def pitch(self) -> float:
        """Median nearest-neighbour distance between the taxels (m)."""
        return pitch(self.pos)


def pitch(pos: np.ndarray) -> float:
    """Median over points of the distance to the nearest other point (m)."""
    d = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def _radius(pos: np.ndarray) -> np.ndarray:
    """Every taxel's receptive radius (m) in a group at ``pos``: the group's :func:`pitch`."""
    return np.full(len(pos), pitch(pos))


def _rotz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def procrustes_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (rad) of the rotation about z that best maps points ``a`` onto ``b`` ((n, 2+), least
    squares over x, y): ``atan2(sum(x_a y_b - y_a x_b), sum(x_a x_b + y_a y_b))``."""
    return float(
        np.arctan2(
            np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
        )
    )


def _slots() -> tuple[int, ...]:
    return tuple(s for s in range(12) if s not in THERMAL_SLOTS)


@dataclass(frozen=True)
class _Module:
    number: int
    origin: np.ndarray  # module frame origin, link frame (m)
    rot: np.ndarray  # module frame axes, link frame
    measured: dict[int, np.ndarray]  # slot -> measured position in the module frame (m)


@functools.cache
def _forearm_modules(model: str, arm: str) -> tuple[tuple[_Module, ...], tuple[np.ndarray, np.ndarray]]:
    """The URDF's forearm skin modules with their measured taxels (module frames) and the DH frame."""
    root, urdf = _urdf_root(model)
    p = ARM_PREFIX[arm]
    poses = _fixed_child_poses(root, f"{p}_forearm")
    if f"{p}_forearm_dh_frame" not in poses:
        raise SimError(f"{urdf}: no {p}_forearm_dh_frame link; the forearm taxels are given in it")
    o, r = poses[f"{p}_forearm_dh_frame"]
    pf = _published(arm, "forearm")
    rows = pf.rows
    pos = rows[:, :3] @ r.T + o
    prefix = f"{p}_forearm_skin_"
    mods = []
    for name, (fo, fr) in sorted(poses.items(), key=lambda kv: kv[0]):
        if not name.startswith(prefix):
            continue
        m = int(name[len(prefix) :])
        centre = 12 * m + CENTRE_SLOT
        if not np.any(rows[centre]):
            raise SimError(f"{pf.path}: module {m} of the URDF has no centre taxel (id {centre})")
        measured = {}
        for s in _slots():
            i = 12 * m + s
            if s == CENTRE_SLOT or (np.any(rows[i]) and not np.array_equal(rows[i], rows[centre])):
                measured[s] = fr.T @ (pos[i] - fo)
        mods.append(_Module(m, fo, fr, measured))
    mods.sort(key=lambda md: md.number)
    return tuple(mods), (o, r)


@functools.cache
def module_template(model: str = DEFAULT_MODEL) -> np.ndarray:
    """The forearm module's triangle of 10 taxels, (12, 3) by slot (thermal slots NaN), in the frame of
    the first complete module (m): the mean of every complete module of both arms, each turned to it."""
    complete = [md for arm in ARMS for md in _forearm_modules(model, arm)[0] if len(md.measured) == 10]
    if not complete:
        raise SimError(f"{model}: no forearm module with all ten taxels measured; no template")
    slots = _slots()
    ref = np.array([complete[0].measured[s] for s in slots])
    acc = np.zeros_like(ref)
    for md in complete:
        pts = np.array([md.measured[s] for s in slots])
        acc += pts @ _rotz(procrustes_angle(pts, ref)).T
    out = np.full((12, 3), np.nan)
    out[list(slots)] = acc / len(complete)
    return out


#: Reflection of the module frame's y: the chirality of a module mounted mirrored.
_MIRROR = np.diag([1.0, -1.0, 1.0])
#: A fit tells a module's chirality when the other one's in-plane RMS error is this many times larger.
CHIRALITY_RATIO = 2.0


@dataclass(frozen=True)
class ModuleFit:
    """How the template sits on one module: ``mirror`` (its slots run the other way round), ``theta``
    (rad, about the module's z) and ``decided`` (False where the measured taxels cannot tell the
    chirality, which is then the nearest decided module's); ``place(slot)``: the slot's position in the
    module frame (m)."""

    mirror: bool
    theta: float
    decided: bool
    template: np.ndarray

    def place(self, slot: int) -> np.ndarray:
        t = _MIRROR @ self.template[slot] if self.mirror else self.template[slot]
        return _rotz(self.theta) @ t


def _fit_chirality(md: _Module, template: np.ndarray) -> tuple[ModuleFit, ModuleFit, float, float]:
    slots = sorted(md.measured)
    pts = np.array([md.measured[s] for s in slots])
    out = []
    for mirror in (False, True):
        t = template[slots] @ _MIRROR.T if mirror else template[slots]
        fit = ModuleFit(mirror, procrustes_angle(t, pts), True, template)
        placed = np.array([fit.place(s) for s in slots])
        out.append((fit, float(np.sqrt(np.mean(np.sum((placed - pts)[:, :2] ** 2, axis=1))))))
    return out[0][0], out[1][0], out[0][1], out[1][1]


@functools.cache
def module_fits(arm: str, model: str = DEFAULT_MODEL) -> dict[int, ModuleFit]:
    """The template's fit on each of ``arm``'s forearm modules: the chirality whose in-plane RMS error is
    :data:`CHIRALITY_RATIO` times smaller than the other's, else (too few taxels to tell) the nearest
    decided module's; the angle by :func:`procrustes_angle` for that chirality."""
    template = module_template(model)
    mods = _forearm_modules(model, arm)[0]
    fits: dict[int, tuple[ModuleFit, ModuleFit, float, float]] = {
        md.number: _fit_chirality(md, template) for md in mods
    }
    decided = {
        n: e0 * CHIRALITY_RATIO <= e1 or e1 * CHIRALITY_RATIO <= e0 for n, (_, _, e0, e1) in fits.items()
    }
    origin = {md.number: md.origin for md in mods}
    out: dict[int, ModuleFit] = {}
    for n, (proper, mirrored, e0, e1) in fits.items():
        if decided[n]:
            out[n] = proper if e0 <= e1 else mirrored
            continue
        near = min(
            (k for k in fits if decided[k]), key=lambda k: float(np.linalg.norm(origin[k] - origin[n]))
        )
        _, _, f0, f1 = fits[near]  # the neighbour's errors decide; the angle is this module's own
        chosen = mirrored if f1 < f0 else proper
        out[n] = ModuleFit(chosen.mirror, chosen.theta, False, template)
    return out


def placement_residuals(model: str = DEFAULT_MODEL) -> dict[tuple[str, int], np.ndarray]:
    """Per (arm, module): the distance (m, 3-D) between each measured taxel and its place by the
    template (:func:`module_fits`), in slot order."""
    out = {}
    for arm in ARMS:
        fits = module_fits(arm, model)
        for md in _forearm_modules(model, arm)[0]:
            f = fits[md.number]
            out[(arm, md.number)] = np.array(
                [np.linalg.norm(f.place(s) - md.measured[s]) for s in sorted(md.measured)]
            )
    return out


@functools.cache
def forearm_taxels(arm: str, model: str = DEFAULT_MODEL) -> TaxelSet:
    """Every taxel of ``arm``'s forearm modules (the URDF's ``*_forearm_skin_N``), link frame: measured
    where the file has its own row, derived from the module template otherwise."""
    mods, (_, r_dh) = _forearm_modules(model, arm)
    fits = module_fits(arm, model)
    pf = _published(arm, "forearm")
    ids, pos, nor, src = [], [], [], []
    for md in mods:
        fit = fits[md.number]
        for s in _slots():
            placed = fit.place(s)
            err = np.linalg.norm((placed - md.measured[s])[:2]) if s in md.measured else 0.0
            if err > MAX_PLACEMENT_ERROR:
                raise SimError(
                    f"{pf.path}: module {md.number} slot {s}: the module template lies {err * 1e3:.1f} mm "
                    f"from the measured taxel in the module's plane (at most {MAX_PLACEMENT_ERROR * 1e3:.1f} "
                    "mm expected)"
                )
            i = 12 * md.number + s
            ids.append(i)
            pos.append(md.origin + md.rot @ md.measured.get(s, placed))
            row_n = pf.rows[i, 3:]
            nor.append(r_dh @ row_n / np.linalg.norm(row_n) if s in md.measured else md.rot[:, 2])
            src.append("measured" if s in md.measured else "derived")
    placed_modules = _modules(_urdf_root(model)[0], arm)
    for n, ref in _SYNTHETIC_MODULES.items():  # Table B.1's modules that the v2 forearm lacks
        if n in fits or ref not in fits or n not in placed_modules:
            continue
        frame = next(md.rot for md in mods if md.number == ref)
        origin = placed_modules[n].pos
        for s in _slots():
            ids.append(12 * n + s)
            pos.append(origin + frame @ fits[ref].place(s))
            nor.append(frame[:, 2])
            src.append("modelled")
    part = body.SkinPart.LEFT_FOREARM if arm == "left" else body.SkinPart.RIGHT_FOREARM
    p = np.array(pos)
    return TaxelSet(
        arm, part, f"{ARM_PREFIX[arm]}_forearm", np.array(ids), p, np.array(nor), tuple(src), _radius(p)
    )  # fmt: skip


@functools.cache
def _hand_dh(model: str, arm: str) -> tuple[np.ndarray, np.ndarray]:
    root, urdf = _urdf_root(model)
    p = ARM_PREFIX[arm]
    poses = _fixed_child_poses(root, f"{p}_hand")
    if f"{p}_hand_dh_frame" not in poses:
        raise SimError(f"{urdf}: no {p}_hand_dh_frame link; the hand taxels are given in it")
    return poses[f"{p}_hand_dh_frame"]


@functools.cache
def palm_taxels(arm: str, model: str = DEFAULT_MODEL) -> TaxelSet:
    """The palm's measured taxels (every non-zero row of the hand file), hand link frame."""
    o, r = _hand_dh(model, arm)
    rows = _published(arm, "hand").rows
    ids = np.flatnonzero(np.any(rows != 0.0, axis=1))
    if np.any(ids < N_FINGERTIP_IDS):
        raise SimError(f"{data_file(arm, 'hand')}: fingertip rows with positions; expected zeros there")
    n = rows[ids, 3:] / np.linalg.norm(rows[ids, 3:], axis=1, keepdims=True)
    part = body.SkinPart.LEFT_HAND if arm == "left" else body.SkinPart.RIGHT_HAND
    p = rows[ids, :3] @ r.T + o
    return TaxelSet(
        arm, part, f"{ARM_PREFIX[arm]}_hand", ids, p, n @ r.T, ("measured",) * len(ids), _radius(p)
    )


#: Taxel ids of the five fingertips: 0 .. 59.
N_FINGERTIP_IDS = FINGERTIP_TAXELS * len(hand.FINGER_ORDER)


def _spiral() -> np.ndarray:
    """(12, 3): the fingertip directions in the cap's frame (z distal, x palm side), unit."""
    k = np.arange(FINGERTIP_TAXELS)
    z = 1.0 - (k + 0.5) / FINGERTIP_TAXELS
    rho = np.sqrt(1.0 - z**2)
    phi = k * GOLDEN_ANGLE
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def fingertip_taxels(
    arm: str, hand_deg: Sequence[float] | np.ndarray, model: str = DEFAULT_MODEL
) -> TaxelSet:
    """The modelled taxels of ``arm``'s five fingertips for the hand posture ``hand_deg`` (9 hand
    joints, deg), hand link frame; computed once per posture."""
    return _fingertips(arm, np.asarray(hand_deg, dtype=np.float64).tobytes(), model)


@functools.cache
def _fingertips(arm: str, hand_key: bytes, model: str) -> TaxelSet:
    hand_deg = np.frombuffer(hand_key, dtype=np.float64)
    o, r = _hand_dh(model, arm)
    palm_out = np.array([0.0, 0.0, palm_sign(arm)])  # DH frame
    dirs = _spiral()
    ids, pos, nor = [], [], []
    tips = {ph.finger: ph for ph in hand.phalanges(arm, hand_deg) if ph.tip}
    for f, finger in enumerate(hand.FINGER_ORDER):
        ph = tips[finger]
        u = (ph.p1 - ph.p0) / np.linalg.norm(ph.p1 - ph.p0)
        x = palm_out - (palm_out @ u) * u  # the palm side, square to the finger
        if np.linalg.norm(x) < 1e-9:  # a finger along the palm normal: any square direction
            x = np.cross(u, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(u, x)
        d = dirs @ np.array([x, y, u])  # (12, 3) DH frame
        ids += list(range(FINGERTIP_TAXELS * f, FINGERTIP_TAXELS * (f + 1)))
        pos.append(ph.p1 + hand.FINGER_RADIUS * d)
        nor.append(d)
    p, n = np.vstack(pos), np.vstack(nor)
    part = body.SkinPart.LEFT_HAND if arm == "left" else body.SkinPart.RIGHT_HAND
    pl = p @ r.T + o
    return TaxelSet(
        arm, part, f"{ARM_PREFIX[arm]}_hand", np.array(ids), pl, n @ r.T, ("modelled",) * len(ids),
        _radius(pl),
    )  # fmt: skip


def hand_taxels(arm: str, hand_deg: Sequence[float] | np.ndarray, model: str = DEFAULT_MODEL) -> TaxelSet:
    """The fingertips' (modelled, for ``hand_deg``, 9 hand joints in deg) and the palm's (measured)
    taxels, hand link frame; computed once per posture (the simulator asks at every skin sample)."""
    return _hand_set(arm, np.asarray(hand_deg, dtype=np.float64).tobytes(), model)


@functools.cache
def _hand_set(arm: str, hand_key: bytes, model: str) -> TaxelSet:
    a, b = _fingertips(arm, hand_key, model), palm_taxels(arm, model)
    return TaxelSet(
        arm, a.skin_part, a.link, np.concatenate([a.ids, b.ids]), np.vstack([a.pos, b.pos]),
        np.vstack([a.normal, b.normal]), a.source + b.source, np.concatenate([a.radius, b.radius]),
    )  # fmt: skip
