"""The model directory: ``model.json``, ``weights.npz`` and ``history.csv``.

* ``weights.npz``: arrays ``W0``, ``W1``, ... (layer l's weights, shape ``(bias_l + n_l, n_{l+1})``, bias row
  first), saved without pickles.
* ``history.csv``: one row per epoch (epoch, train_mse, test_mse, wall_s, ...).
* ``model.json``: ``format`` (:data:`FORMAT`) and ``version`` (:data:`VERSION`), the package version that
  wrote it, the codec configuration, the network (layer sizes, bias flags, dtype), the recipe and its
  hyperparameters, the dataset fingerprint, the training summary, and the SHA-256 of the weights file.

Every file is written through :mod:`bodyschema._io` (temporary file, then rename), ``model.json`` last: a
directory without it is not a model. :func:`load` checks all of this and raises :class:`ModelError` naming
the file and what it expected.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from bodyschema import __version__
from bodyschema._io import MODEL_FORMAT, atomic_open, atomic_path, output_dir, write_json
from bodyschema.coding import DECODERS, CodingError, NetworkCodec
from bodyschema.model.forward import ForwardModel
from bodyschema.model.network import ModelError, Network
from bodyschema.model.thresholds import check_thresholds

FORMAT = MODEL_FORMAT
VERSION = 1
MODEL_JSON = "model.json"
WEIGHTS = "weights.npz"
HISTORY = "history.csv"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save(
    model: ForwardModel, out: str | os.PathLike[str], config: dict[str, Any], *, overwrite: bool = True
) -> Path:
    """Write ``model`` to directory ``out``; ``config`` fills ``model.json``. The files are written into
    a fresh folder beside ``out``, swapped in once complete (:func:`bodyschema._io.output_dir`); ``out``
    may be missing, empty or a model (replaced only with ``overwrite``)."""
    with output_dir(out, "model", overwrite=overwrite) as tmp:
        doc = _write(model, tmp, config)
    model.config = doc
    return Path(out)


def _write(model: ForwardModel, out: Path, config: dict[str, Any]) -> dict[str, Any]:
    net = model.network
    with atomic_path(out / WEIGHTS) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{f"W{li}": w for li, w in enumerate(net.weights)})
    with atomic_open(out / HISTORY) as fh:
        model.history.to_csv(fh, index=False, lineterminator="\n")
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "bodyschema_version": __version__,
        **config,
        "codec": model.codec.config(),
        "network": {
            "sizes": net.sizes,
            "layer_bias": list(net.biases),
            "activation": "logistic",
            "hidden_activation": net.hidden_activation,
            "skip": net.skip,
            "skip_blocks": None if net.skip_blocks is None else [list(b) for b in net.skip_blocks],
            "dtype": str(net.dtype),
        },
        "files": {"weights": WEIGHTS, "weights_sha256": _sha256(out / WEIGHTS), "history": HISTORY},
    }
    write_json(out / MODEL_JSON, doc)
    return doc


def _read_config(path: Path) -> dict[str, Any]:
    if not path.is_dir():
        raise ModelError(
            f"model {path} is not a directory; expected one holding {MODEL_JSON}, {WEIGHTS}, {HISTORY}"
        )
    cfg_path = path / MODEL_JSON
    if not cfg_path.is_file():
        raise ModelError(f"{cfg_path} is missing; expected a bodyschema model directory")
    try:
        doc = json.loads(cfg_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{cfg_path} is not valid JSON ({exc}); expected a {FORMAT} description") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ModelError(f"{cfg_path}: format is {got!r}; expected {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ModelError(
            f"{cfg_path}: {FORMAT} version {doc.get('version')!r} (written by bodyschema "
            f"{doc.get('bodyschema_version', '?')}); this bodyschema {__version__} reads version {VERSION}"
        )
    for key in ("codec", "network", "files"):
        if not isinstance(doc.get(key), dict):
            raise ModelError(f"{cfg_path}: missing the {key!r} section")
    return doc


def load(path: str | os.PathLike[str]) -> ForwardModel:
    """Read a model directory written by :func:`bodyschema.model.train`."""
    path = Path(path)
    doc = _read_config(path)
    cfg_path = path / MODEL_JSON
    try:
        codec = NetworkCodec.from_config(doc["codec"])
    except CodingError as exc:
        raise ModelError(f"{cfg_path}: {exc}") from exc
    files, netcfg = doc["files"], doc["network"]
    wpath = path / str(files.get("weights", WEIGHTS))
    if not wpath.is_file():
        raise ModelError(f"{wpath} is missing; expected the model's weights")
    if files.get("weights_sha256") and _sha256(wpath) != files["weights_sha256"]:
        raise ModelError(
            f"{wpath} does not match the SHA-256 recorded in {cfg_path}; the file is corrupt or replaced"
        )
    sizes, biases = _layers(netcfg, cfg_path)
    try:
        with np.load(wpath, allow_pickle=False) as z:
            weights = [z[f"W{li}"] for li in range(len(biases))]
    except (KeyError, TypeError, ValueError, OSError, zipfile.BadZipFile) as exc:
        raise ModelError(
            f"{wpath}: cannot read the weights ({exc}); expected arrays W0..W{len(biases) - 1}"
        ) from exc
    skip = bool(netcfg.get("skip", False))
    for li, (w, b) in enumerate(zip(weights, biases, strict=True)):
        want = (sizes[li] + b + (sizes[0] if skip and li == len(biases) - 1 else 0), sizes[li + 1])
        if w.shape != want:
            raise ModelError(f"{wpath}: W{li} has shape {w.shape}; expected {want} from {cfg_path}")
        if not np.all(np.isfinite(w)):
            raise ModelError(f"{wpath}: W{li} holds NaN or infinite weights")
    th = doc.get("touch_thresholds")
    if th is not None and not isinstance(th, dict):
        raise ModelError(f"{cfg_path}: touch_thresholds is a {type(th).__name__}; expected an object")
    thresholds = None if th is None else check_thresholds(th.get("values"), str(cfg_path))
    try:
        blocks = netcfg.get("skip_blocks")
        if blocks is not None and not isinstance(blocks, list):
            raise ModelError(f"skip_blocks is a {type(blocks).__name__}; expected a list of [r0, r1, c0, c1]")
        network = Network(
            weights, biases, skip, str(netcfg.get("hidden_activation", "logistic")), skip_blocks=blocks
        )
        decoder = str(doc.get("decoder", "thesis"))
        if decoder not in DECODERS:
            raise ModelError(f"unknown decoder {decoder!r}; expected one of {DECODERS}")
    except ModelError as exc:
        raise ModelError(f"{cfg_path}: {exc}") from exc
    hpath = path / str(files.get("history", HISTORY))
    try:
        history = pd.read_csv(hpath) if hpath.is_file() else pd.DataFrame()
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise ModelError(f"{hpath}: cannot read the training history ({exc}); expected a CSV") from exc
    return ForwardModel(network, codec, doc, history, decoder=decoder, thresholds=thresholds)


def _layers(netcfg: dict[str, Any], cfg_path: Path) -> tuple[list[int], list[bool]]:
    """The network section's ``sizes`` (units per layer, input first) and ``layer_bias`` (one flag per
    weight layer), checked: a :class:`ModelError` naming ``cfg_path`` otherwise."""
    sizes, flags = netcfg.get("sizes"), netcfg.get("layer_bias")
    if not (
        isinstance(sizes, list)
        and all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in sizes)
    ):
        raise ModelError(f"{cfg_path}: network.sizes is {sizes!r}; expected a list of positive integers")
    if not (isinstance(flags, list) and all(isinstance(b, bool) for b in flags)):
        raise ModelError(f"{cfg_path}: network.layer_bias is {flags!r}; expected a list of true/false")
    if len(sizes) < 2 or len(sizes) != len(flags) + 1:
        raise ModelError(
            f"{cfg_path}: {len(sizes)} layer sizes and {len(flags)} bias flags; expected one flag per weight "
            "layer (one size more than flags, at least two sizes)"
        )
    return sizes, flags
