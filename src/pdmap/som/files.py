"""Saving and loading maps: an ``.npz`` without pickle, with versioned JSON metadata inside.

The file holds the map's state (:meth:`pdmap.SOM.state`): the weights in
scaled units, the column scaling, the training support (residuals that
:meth:`pdmap.SOM.outside` needs) and the metadata: the parameters, the
lattice, the current values of equation 8, the number of updates, the
feature names. It is written atomically (:mod:`pdmap.atomic`).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from pdmap import atomic
from pdmap.som import memory, prediction

if TYPE_CHECKING:
    from pdmap.som.estimator import SOM

FORMAT_VERSION = 6
#: Versions :func:`load` reads (version 1 files carry no training support; versions 1 and 2
#: hold 2-D lattices as rows and cols; before version 4 no hit counts and no smoothing, so
#: such maps read out their weights unsmoothed; before version 5 no memory, so such maps
#: read out the pressures as recorded; before version 6 no ridge parameter, so such maps
#: read out with the ridge of their time, :data:`pdmap.som.prediction.PREVIOUS_RIDGE`).
READABLE_VERSIONS = (1, 2, 3, 4, 5, 6)
_ARRAYS = {
    "weights": "weights_",
    "offset": "offset_",
    "scale": "scale_",
    "support": "support_",
    "hits": "hits_",
    "readout_offsets": "readout_offsets_",
}


def map_path(path: str | Path) -> Path:
    """Where :func:`save` writes: ``path`` itself when it ends in ``.npz``, else ``path`` with
    ``.npz`` appended (``model.v1.1`` → ``model.v1.1.npz``: nothing in the name is replaced)."""
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def save(som: SOM, path: str | Path) -> Path:
    """Write the map's :meth:`~pdmap.SOM.state` to an ``.npz`` (no pickle), metadata as JSON
    inside; returns the path written (:func:`map_path`)."""
    state = som.state()
    path = map_path(path)
    params = dict(state["params"])
    params["init"] = params["init"] if isinstance(params["init"], str) else "array"
    metadata = {
        "format_version": FORMAT_VERSION,
        "params": params,
        "lattice_shape": list(som.lattice.shape),
        "dim": int(state["weights_"].shape[-1]),
        "sigma_current": state["sigma_"],
        "gamma_current": state["gamma_"],
        "n_updates": state["n_updates_"],
        "feature_names": state["feature_names"],
        "rng_state": state["rng_"].bit_generator.state if state["rng_"] is not None else None,
        "trained_on": state["trained_on_"],
        "smoothing_current": state["smoothing_"],
        "compensation": memory.compensation_to_json(state["compensation_"]),
    }
    support = state["support_"] if state["support_"] is not None else np.zeros((0, metadata["dim"]))
    path.parent.mkdir(parents=True, exist_ok=True)
    # atomically (pdmap.atomic): an interrupt or a full disk never destroys the previous map
    with atomic.replacing(path, "wb") as stream:
        np.savez(
            stream,
            weights=state["weights_"],
            offset=state["offset_"],
            scale=state["scale_"],
            support=support,
            hits=state["hits_"] if state["hits_"] is not None else np.zeros(0),
            readout_offsets=_or_empty(state["readout_offsets_"]),
            metadata=np.frombuffer(json.dumps(metadata).encode(), dtype=np.uint8),
        )
    return path


def load(path: str | Path, cls: type[SOM]) -> SOM:
    """Read a map written by :func:`save` as a ``cls``; a damaged file, an unknown version or
    inconsistent contents fail with a ``ValueError`` naming the file.

    Initial weights given as an array are not saved: such a map reloads with
    ``init="pca"`` for any later ``fit`` (``partial_fit`` continues from its weights).
    ``path`` may omit ``.npz``, as for :func:`save`.
    """
    path = Path(path)
    if not path.exists() and map_path(path).exists():
        path = map_path(path)
    try:
        with path.open("rb") as handle:
            archive = np.load(handle, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise TypeError(f"a single array ({type(archive).__name__}), not a map archive")
            with archive:
                arrays = {key: archive[key] for key in ("weights", "offset", "scale", "metadata")}
                for key in ("support", "hits", "readout_offsets"):
                    arrays[key] = archive[key] if key in archive.files else None
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: map file not found") from None
    except (zipfile.BadZipFile, KeyError, TypeError, ValueError, OSError, EOFError) as error:
        raise ValueError(f"{path}: not a readable pdmap SOM file ({error})") from error
    try:
        meta = json.loads(arrays["metadata"].tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: damaged metadata ({error})") from error
    if not isinstance(meta, dict) or meta.get("format_version") not in READABLE_VERSIONS:
        version = meta.get("format_version") if isinstance(meta, dict) else None
        raise ValueError(
            f"{path}: SOM format version {version!r} is not supported "
            f"(this pdmap reads versions {READABLE_VERSIONS})"
        )
    try:
        state = _state(meta, arrays)
        return cls.from_state(state)
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(
            f"{path}: inconsistent map file ({type(error).__name__}: {error})"
        ) from None


def _state(meta: dict, arrays: dict) -> dict:
    """The :meth:`~pdmap.SOM.state` a file's metadata and arrays describe."""
    if meta["format_version"] >= 3:
        params = dict(meta["params"])
    else:  # rows and cols, the hyperparameters at the top level
        names = ("rows", "cols", "seed", "sigma", "sigma_final", "gamma", "gamma_final", "eta")
        params = {name: meta[name] for name in names} | {"init": meta["init"]}
    if params["init"] == "array":
        params["init"] = "pca"
    if meta["format_version"] < 6:
        params["ridge"] = prediction.PREVIOUS_RIDGE
    state = {"params": params}
    for key, name in _ARRAYS.items():
        value = arrays[key]
        if value is not None and not np.all(np.isfinite(value)):
            raise ValueError(f"{key} holds values that are not finite")
        state[name] = None if value is None or not value.size else value.astype(float)
    dim = meta["dim"]
    if (
        state["offset_"] is None
        or state["offset_"].shape != (dim,)
        or state["scale_"].shape != (dim,)
    ):
        raise ValueError(f"offset and scale must have {dim} values")
    if state["weights_"] is None or state["weights_"].shape[-1] != dim:
        raise ValueError(f"weights must have {dim} columns")
    state.update(
        sigma_=float(meta["sigma_current"]),
        gamma_=float(meta["gamma_current"]),
        n_updates_=int(meta["n_updates"]),
        feature_names=meta["feature_names"],
        rng_=_generator(meta.get("rng_state")),
        trained_on_=meta.get("trained_on"),
        smoothing_=meta.get("smoothing_current"),
        compensation_=memory.compensation_from_json(meta.get("compensation")),
    )
    return state


def _or_empty(array: NDArray | None) -> NDArray:
    return np.zeros(0) if array is None else array


def _generator(saved: dict | None) -> np.random.Generator | None:
    """The sample-order generator as it was saved (None: the map's seed starts a new one)."""
    if saved is None:
        return None
    rng = np.random.default_rng()
    if saved.get("bit_generator") != type(rng.bit_generator).__name__:
        raise ValueError(f"unknown random generator {saved.get('bit_generator')!r}")
    rng.bit_generator.state = saved
    return rng


def training_key(X: NDArray, **fit_options: object) -> str:
    """A key of training data ``(n, d)``, ``fit`` options and the file format: equal keys,
    equal training."""
    digest = hashlib.sha256(np.ascontiguousarray(X, dtype=np.float64).tobytes())
    digest.update(str(np.shape(X)).encode())
    digest.update(f"format {FORMAT_VERSION}".encode())  # a map of an older format is retrained
    options = {k: _digest(v) if isinstance(v, np.ndarray) else v for k, v in fit_options.items()}
    digest.update(json.dumps(options, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def _digest(array: NDArray) -> str:
    """An array in a key by its contents (``str`` would elide the middle of a long one)."""
    return hashlib.sha256(
        np.ascontiguousarray(array).tobytes() + str(array.dtype).encode()
    ).hexdigest()


def load_or_fit(path: str | Path, som: SOM, X: NDArray, **fit_options: object) -> tuple[SOM, bool]:
    """The map saved at ``path`` if it is ``som`` trained on ``X`` with ``fit_options``, else
    ``som.fit(X, **fit_options)``, saved there; returns the map and whether it was loaded.

    Notebooks 04-07 take the maps notebook 03 wrote this way: a map is reused
    only when its parameters, its training data and its ``fit`` options are all
    the ones asked for, so a parameter changed in one notebook never silently
    carries over to another. Loading is exact: the map, its support and its
    sample-order generator are the ones training left.
    """
    path = map_path(path)
    options = {
        "mode": "online",
        "epochs": 100,
        "shuffle": True,
        "feature_names": None,
        "series": None,
        "sample_interval_s": memory.DEFAULT_SAMPLE_INTERVAL_S,
    }
    options |= {k: v for k, v in fit_options.items() if k in options}  # what changes training
    if options["feature_names"] is not None:
        options["feature_names"] = list(options["feature_names"])
    if options["series"] is not None:
        options["series"] = np.asarray(options["series"])
    wanted = training_key(np.asarray(X, dtype=float), **options)
    if path.is_file() and isinstance(som.init, str):
        saved = load(path, type(som))
        if saved.trained_on_ == wanted and saved.get_params() == som.get_params():
            return saved, True
    som.fit(X, **fit_options)
    save(som, path)
    return som, False
