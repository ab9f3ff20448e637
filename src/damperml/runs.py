"""Run files: one simulated run per file, what the simulate stage writes and every later stage reads.

``data/raw/<campaign>/<run_id>.npz`` holds ``time_s`` (n,), ``distance_m`` (n,), ``acc``
(n, n_sensors) float64 [m/s^2], ``channels`` (n_sensors,) (the sensors' names, the columns of
``acc``), optional extra arrays (``wheel_force_y_N`` ...) and ``meta_json``, a JSON string with
at least :data:`RUN_META_REQUIRED`. The meta's ``sensors`` records the sensor layout
(:meth:`damperml.channels.SensorLayout.to_meta`); a file without it predates the layout as
data and holds the study's 36 channels (:data:`damperml.channels.CHANNELS`,
:func:`damperml.channels.study_layout`). Files are written atomically (:func:`damperml.io.atomic_write`)
and byte-for-byte reproducibly (fixed zip timestamps), so the same run gives the same file;
:func:`run_input_hash` is the hash of everything that defines a run, by which the simulate
stage skips runs that exist.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from damperml.channels import CHANNELS, SensorLayout, channel_difference, study_layout
from damperml.io import atomic_write, canonical_json, jsonable

__all__ = [
    "HASH_SCHEMA",
    "RUN_FORMAT_VERSION",
    "RUN_ARRAYS_REQUIRED",
    "RUN_META_REQUIRED",
    "RunFileError",
    "RunRecord",
    "run_input_hash",
    "write_run",
    "read_run",
    "read_run_meta",
]

RUN_FORMAT_VERSION = 1
"""Version of the run file layout; stored in ``meta_json`` as ``run_format``."""


HASH_SCHEMA = 2
"""Version of what :func:`run_input_hash` is computed over for a simulated run; stored in
``meta_json`` as ``hash_schema`` (absent: schema 1). :mod:`damperml.migrations` says what
changed and how older files are recognised."""


RUN_ARRAYS_REQUIRED: tuple[str, ...] = ("time_s", "distance_m", "acc")
"""Arrays every run file holds (plus ``channels`` and ``meta_json``, added by :func:`write_run`)."""


RUN_META_REQUIRED: tuple[str, ...] = (
    "run_id",
    "campaign",
    "scenario",
    "category",
    "damper_fractions",
    "speed_kmh",
    "seed",
    "fs_hz",
    "sections",
)
"""Keys ``meta`` must hold. ``track``, ``input_hash`` and any other JSON value are optional."""


_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
"""Fixed member timestamp: ``np.savez`` stamps the wall clock, which makes files differ."""


_SAMPLING_RTOL = 1e-6
"""Allowed relative deviation of a time step from ``1 / fs_hz``."""


class RunFileError(ValueError):
    """A run file is truncated, corrupt or does not match the run file format."""


@dataclass(frozen=True)
class RunRecord:
    """One simulated run as read from a run file.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Sample times [s], uniformly spaced at ``meta["fs_hz"]``.
    distance_m : ndarray, shape (n,)
        Distance of the vehicle along the track [m], non-decreasing.
    acc : ndarray, shape (n, n_sensors), float64
        Accelerations [m/s^2], one column per sensor of :attr:`layout`.
    channels : tuple of str
        The channel (sensor) names, the columns of ``acc``.
    extra : dict of str to ndarray
        Any further arrays of the file (e.g. ``wheel_force_y_N``).
    meta : dict
        The parsed ``meta_json`` (see :data:`RUN_META_REQUIRED`).
    content_hash : str
        sha256 (hex) of the arrays and the canonical meta JSON; independent of the zip
        container, so equal runs have equal hashes.
    path : Path or None
        The file it was read from.
    """

    time_s: np.ndarray
    distance_m: np.ndarray
    acc: np.ndarray
    channels: tuple[str, ...]
    extra: dict[str, np.ndarray]
    meta: dict[str, Any]
    content_hash: str
    path: Path | None = None

    @property
    def run_id(self) -> str:
        """The run's id (``meta["run_id"]``)."""
        return str(self.meta["run_id"])

    @property
    def fs_hz(self) -> float:
        """Sampling rate [Hz] (``meta["fs_hz"]``)."""
        return float(self.meta["fs_hz"])

    @functools.cached_property
    def layout(self) -> SensorLayout:
        """The sensor layout the run was recorded with (meta ``sensors``, checked when the file
        was read; a file that does not record one holds the study's 36 channels:
        :func:`damperml.channels.study_layout`)."""
        if "sensors" in self.meta:
            return SensorLayout.from_meta(self.meta["sensors"], checked=True)
        return study_layout()

    @property
    def sections(self) -> list[tuple[int, float, float]]:
        """Analysis sections ``(number, start_m, end_m)``, half-open ``[start_m, end_m)``."""
        return [(int(n), float(a), float(b)) for n, a, b in self.meta["sections"]]


def run_input_hash(obj: Mapping) -> str:
    """Stable sha256 of a JSON-able mapping (e.g. everything a run is simulated from).

    Parameters
    ----------
    obj : mapping
        Nested mappings/sequences of str, int, float, bool, None (numpy scalars, arrays,
        tuples, paths and OmegaConf containers are converted). Key order does not matter.

    Returns
    -------
    str
        64 hex digits.

    Raises
    ------
    ValueError
        A value is not JSON-serialisable or is NaN/inf.

    Examples
    --------
    >>> run_input_hash({"a": 1, "b": [1.0, 2]}) == run_input_hash({"b": [1.0, 2], "a": 1})
    True
    """
    if not isinstance(obj, Mapping) and not hasattr(obj, "items"):
        raise ValueError(f"obj = {obj!r}: expected a mapping")
    try:
        text = canonical_json(obj)
    except ValueError as err:
        raise ValueError(f"run_input_hash: {err}") from None
    return hashlib.sha256(text.encode()).hexdigest()


def _arrays_hash(arrays: Mapping[str, np.ndarray], meta: Mapping) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(canonical_json(meta).encode())
    return h.hexdigest()


def _check_sections(sections: Any, where: str) -> None:
    try:
        rows = [(int(n), float(a), float(b)) for n, a, b in sections]
    except (TypeError, ValueError):
        raise RunFileError(
            f"{where}: sections = {sections!r}; expected [[number, start_m, end_m], ...]"
        ) from None
    if not rows:
        raise RunFileError(f"{where}: sections is empty")
    for n, a, b in rows:
        if not b > a:
            raise RunFileError(f"{where}: section {n} has end_m = {b} <= start_m = {a}")
    numbers = [r[0] for r in rows]
    if len(set(numbers)) != len(numbers):
        raise RunFileError(f"{where}: section numbers = {numbers} are not unique")


def _validate_run(arrays: Mapping[str, np.ndarray], meta: Mapping, where: str) -> None:
    """Raise RunFileError unless arrays and meta follow the run file format."""
    missing = [k for k in RUN_ARRAYS_REQUIRED if k not in arrays]
    if missing:
        raise RunFileError(f"{where}: missing arrays {missing}")
    missing = [k for k in RUN_META_REQUIRED if k not in meta]
    if missing:
        raise RunFileError(f"{where}: meta lacks {missing}")
    t, d, acc = arrays["time_s"], arrays["distance_m"], arrays["acc"]
    n = t.shape[0] if t.ndim == 1 else -1
    if t.ndim != 1 or n < 2:
        raise RunFileError(f"{where}: time_s has shape {t.shape}; expected (n,) with n >= 2")
    if d.shape != (n,):
        raise RunFileError(f"{where}: distance_m has shape {d.shape}; expected ({n},)")
    channels = tuple(str(c) for c in arrays.get("channels", CHANNELS))
    if acc.shape != (n, len(channels)):
        raise RunFileError(f"{where}: acc has shape {acc.shape}; expected ({n}, {len(channels)}) "
                           f"for its {len(channels)} channels")
    if acc.dtype != np.float64:
        raise RunFileError(f"{where}: acc has dtype {acc.dtype}; expected float64")
    if "sensors" in meta:
        try:
            recorded = SensorLayout.from_meta(meta["sensors"]).names
        except (KeyError, TypeError, ValueError) as err:
            raise RunFileError(f"{where}: meta sensors is not a sensor layout ({err})") from None
        expected, what = recorded, "the sensor layout its meta records"
    else:  # a file from before the layout was recorded: the study's 36 channels
        expected, what = CHANNELS, "damperml.channels.CHANNELS (no layout recorded)"
    if channels != expected:
        raise RunFileError(f"{where}: channels differ from {what} "
                           f"({channel_difference(channels, expected)})")
    for name in ("time_s", "distance_m", "acc"):
        if not np.all(np.isfinite(arrays[name])):
            raise RunFileError(f"{where}: {name} holds NaN or inf")
    fs = float(meta["fs_hz"])
    if not fs > 0:
        raise RunFileError(f"{where}: fs_hz = {meta['fs_hz']!r}; expected > 0")
    dt = np.diff(t)
    if np.max(np.abs(dt * fs - 1.0)) > _SAMPLING_RTOL:
        raise RunFileError(f"{where}: time_s is not uniformly sampled at fs_hz = {fs}")
    if np.any(np.diff(d) < 0):
        raise RunFileError(f"{where}: distance_m decreases; expected a forward run")
    _check_sections(meta["sections"], where)


def write_run(path: str | os.PathLike, arrays: Mapping[str, np.ndarray], meta: Mapping) -> Path:
    """Write one simulated run to ``path`` (``.npz``), atomically and reproducibly.

    Parameters
    ----------
    path : path-like
        Target file, conventionally ``data/raw/<campaign>/<run_id>.npz``; parent directories
        are created.
    arrays : mapping of str to ndarray
        ``time_s`` (n,) [s], ``distance_m`` (n,) [m], ``acc`` (n, n_sensors) [m/s^2] (cast
        to float64), ``channels`` (n_sensors,) (the names of meta ``sensors``; without
        ``sensors`` they must be, and default to, the study's ``CHANNELS``) and extra numeric
        arrays of any shape (names must not be ``meta_json``).
    meta : mapping
        JSON-able run description with at least :data:`RUN_META_REQUIRED`: ``run_id``,
        ``campaign``, ``scenario``, ``category``, ``damper_fractions`` {damper: fraction},
        ``speed_kmh``, ``seed``, ``fs_hz``, ``sections`` [[number, start_m, end_m], ...];
        conventionally also ``track``, ``sensors`` (the layout) and ``input_hash`` (see
        :func:`run_input_hash`).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        (:class:`RunFileError`) Missing arrays or meta keys, wrong shapes, channel names or
        dtype, non-uniform time, decreasing distance, bad sections; or meta not JSON-able.
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path = {str(path)!r}: expected a .npz file")
    if "meta_json" in arrays:
        raise ValueError("arrays: 'meta_json' is reserved; pass the meta mapping instead")
    out: dict[str, np.ndarray] = {}
    for name, value in arrays.items():
        a = np.asarray(value)
        if a.dtype == object:
            raise ValueError(f"arrays[{name!r}] has dtype object; only plain arrays are stored")
        out[str(name)] = a
    for name in RUN_ARRAYS_REQUIRED:
        if name in out:
            out[name] = np.ascontiguousarray(out[name], dtype=np.float64)
    meta = dict(jsonable(meta, "meta"))
    if "channels" not in out:
        try:
            default = [e["name"] for e in meta["sensors"]] if "sensors" in meta else CHANNELS
        except (KeyError, TypeError):
            raise RunFileError(f"write_run({path.name}): meta sensors is not a sensor layout "
                               "(a list of {name, body, point_m, axis, x_from, tags})") from None
        out["channels"] = np.asarray([str(c) for c in default])
    out["channels"] = np.asarray([str(c) for c in out["channels"]])
    meta.setdefault("run_format", RUN_FORMAT_VERSION)
    _validate_run(out, meta, f"write_run({path.name})")
    out["meta_json"] = np.asarray(canonical_json(meta))

    def write(tmp: str) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
            for name in sorted(out):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                with zf.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, out[name], allow_pickle=False)

    return atomic_write(path, write)


def read_run(path: str | os.PathLike) -> RunRecord:
    """Read and validate a run file written by :func:`write_run`.

    Parameters
    ----------
    path : path-like
        A ``.npz`` run file.

    Returns
    -------
    RunRecord

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        (:class:`RunFileError`) The file is truncated or not a zip/npz, lacks arrays or meta
        keys, or its shapes, dtype, channels, sampling or sections do not match the format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise RunFileError(
            f"run file {str(path)!r} is truncated or not a valid .npz ({type(err).__name__}: {err})"
        ) from None
    if "meta_json" not in arrays:
        raise RunFileError(f"run file {str(path)!r} has no meta_json")
    try:
        meta = json.loads(str(arrays.pop("meta_json")))
    except json.JSONDecodeError as err:
        raise RunFileError(f"run file {str(path)!r}: meta_json is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise RunFileError(f"run file {str(path)!r}: meta_json is not a JSON object")
    if "channels" not in arrays:
        raise RunFileError(f"run file {str(path)!r} has no channels array")
    _validate_run(arrays, meta, f"run file {str(path)!r}")
    content_hash = _arrays_hash(arrays, meta)
    core = {"time_s", "distance_m", "acc", "channels"}
    return RunRecord(
        time_s=arrays["time_s"],
        distance_m=arrays["distance_m"],
        acc=arrays["acc"],
        channels=tuple(str(c) for c in arrays["channels"]),
        extra={k: v for k, v in arrays.items() if k not in core},
        meta=meta,
        content_hash=content_hash,
        path=path,
    )


def read_run_meta(path: str | os.PathLike) -> dict:
    """Read only the metadata of a run file (no arrays loaded, nothing hashed).

    What a resume check needs (``meta["input_hash"]``): a campaign of hundreds of runs is
    checked without reading gigabytes of signals.

    Raises
    ------
    FileNotFoundError, RunFileError
        As :func:`read_run` for a missing, truncated or meta-less file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as npz:
            text = str(npz["meta_json"]) if "meta_json" in npz.files else None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        raise RunFileError(
            f"run file {str(path)!r} is truncated or not a valid .npz ({type(err).__name__}: {err})"
        ) from None
    if text is None:
        raise RunFileError(f"run file {str(path)!r} has no meta_json")
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as err:
        raise RunFileError(f"run file {str(path)!r}: meta_json is not valid JSON ({err})") from None
    if not isinstance(meta, dict):
        raise RunFileError(f"run file {str(path)!r}: meta_json is not a JSON object")
    return meta
