"""Saving and loading maps: an ``.npz`` without pickle, with versioned JSON metadata inside.

The file holds the weights in scaled units, the column scaling, the training
support (residuals that :meth:`pdmap.SOM.outside` needs) and the metadata:
lattice, hyperparameters, the current values of equation 8, the number of
updates. It is written atomically (:mod:`pdmap.atomic`).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pdmap import atomic

if TYPE_CHECKING:
    from pdmap.som import SOM

FORMAT_VERSION = 2
#: Versions :func:`load` reads (version 1 files carry no training support).
READABLE_VERSIONS = (1, 2)


def save(som: SOM, path: str | Path) -> Path:
    """Write the map to an ``.npz`` (no pickle) with its metadata as JSON inside."""
    som._require_fitted()
    path = Path(path).with_suffix(".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {
        "format_version": FORMAT_VERSION,
        "rows": som.rows,
        "cols": som.cols,
        "dim": int(som.weights_.shape[-1]),
        "seed": som.seed,
        "init": som.init if isinstance(som.init, str) else "array",
        "sigma": som.sigma,
        "sigma_final": som.sigma_final,
        "gamma": som.gamma,
        "gamma_final": som.gamma_final,
        "eta": som.eta,
        "sigma_current": som.sigma_,
        "gamma_current": som.gamma_,
        "n_updates": som.n_updates_,
        "feature_names": som.feature_names,
    }
    support = som.support_ if som.support_ is not None else np.zeros((0, metadata["dim"]))
    # atomically (pdmap.atomic): an interrupt or a full disk never destroys the previous map
    with atomic.replacing(path, "wb") as stream:
        np.savez(
            stream,
            weights=som.weights_,
            offset=som.offset_,
            scale=som.scale_,
            support=support,
            metadata=np.frombuffer(json.dumps(metadata).encode(), dtype=np.uint8),
        )
    return path


def load(path: str | Path, cls: type[SOM]) -> SOM:
    """Read a map written by :func:`save` as a ``cls``; a damaged file or unknown version fails clearly.

    Initial weights given as an array are not saved: such a map reloads with
    ``init="pca"`` for any later ``fit`` (``partial_fit`` continues from its weights).
    """
    path = Path(path)
    try:
        with path.open("rb") as handle, np.load(handle, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in ("weights", "offset", "scale", "metadata")}
            arrays["support"] = archive["support"] if "support" in archive.files else None
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as error:
        raise ValueError(f"{path}: not a readable pdmap SOM file ({error})") from error
    try:
        meta = json.loads(arrays["metadata"].tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: damaged metadata ({error})") from error
    if meta.get("format_version") not in READABLE_VERSIONS:
        raise ValueError(
            f"{path}: SOM format version {meta.get('format_version')!r} is not supported "
            f"(this pdmap reads versions {READABLE_VERSIONS})"
        )
    shape = (meta["rows"], meta["cols"], meta["dim"])
    if arrays["weights"].shape != shape or arrays["offset"].shape != (meta["dim"],):
        raise ValueError(f"{path}: weights {arrays['weights'].shape} do not match {shape}")
    som = cls(
        meta["rows"],
        meta["cols"],
        meta["seed"],
        sigma=meta["sigma"],
        sigma_final=meta["sigma_final"],
        gamma=meta["gamma"],
        gamma_final=meta["gamma_final"],
        eta=meta["eta"],
        init=meta["init"] if meta["init"] != "array" else "pca",
    )
    som.weights_ = arrays["weights"].astype(float)
    som.offset_, som.scale_ = arrays["offset"].astype(float), arrays["scale"].astype(float)
    som.sigma_, som.gamma_ = meta["sigma_current"], meta["gamma_current"]
    som.n_updates_, som.feature_names = meta["n_updates"], meta["feature_names"]
    support = arrays["support"]
    som.support_ = support.astype(float) if support is not None and support.size else None
    return som
