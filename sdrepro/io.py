"""Run outputs and checkpoints: atomic files, trajectory, time series, metadata, summary.

An output directory of ``sdrepro run`` holds

* ``trajectory.npz`` — ``t`` (T,) sampling strains, ``box`` = (h_x, h_y) [a],
  ``offsets`` (T,) Lees-Edwards offsets [a], and the arrays of the declared
  observers (``positions`` (T, N, 2) [a], ``velocities`` (T, N, 2) [gdot a],
  ``omega`` (T, N) [gdot], ``eta`` (T,)), the layout that
  ``sdrepro.analysis.trajectory.Trajectory.from_npz`` reads;
* ``timeseries.csv`` — one row per sample: ``strain`` and the scalar columns of
  the declared observers (eta and its parts, min_gap, counts, step sizes);
* ``metadata.json`` — the scene (as a dict), its hash, seed, git revision,
  package versions, wall time and step counts;
* ``summary.json`` — ``eta_mean``, ``eta_std_error`` (sub-average method,
  :func:`sdrepro.observers.block_average`) over strain >= T_e, ``min_gap``,
  ``overlaps``, ``steps``, ``wall_s``, ``complete``;
* ``checkpoint.npz`` — everything needed to continue the run bitwise;
* ``trajectory.gsd`` — the same samples as a GSD (HOOMD schema) trajectory
  for freud, OVITO, MDAnalysis and HOOMD (:mod:`sdrepro.gsd_io`), appended
  frame by frame.

Schema and units: ``trajectory.npz``, ``metadata.json``, ``summary.json`` and
``trajectory.gsd`` carry ``schema_version`` (:data:`SCHEMA_VERSION`) and a
units record (:func:`schema_record`); files without it are version 0 and
otherwise the same. ``checkpoint.npz`` has its own :data:`CHECKPOINT_VERSION`.
``timeseries.csv`` stays a plain CSV (header row, one row per sample); the
units of its columns are in ``metadata.json`` (``fields.timeseries``). The
README section "Output files and schema" documents every field.

Every file is written atomically (temporary file in the same directory,
flushed and fsynced, then ``os.replace``), so a killed run never leaves a
half-written file; files are created with the user's permissions (mode 0666
less the umask, as ``open()`` would), not the 0600 of ``tempfile.mkstemp``.
``summary.json`` is written last and only by a finished run: a directory
without it is not a complete result.

Checkpoints store the engine state generically: any (nested) frozen
dataclass from the ``sdrepro`` package, NumPy arrays (bitwise), Python
scalars, tuples, lists, dicts and ``numpy.random.Generator`` objects (with
their bit-generator state) are encoded, and nothing else is accepted, so a
state that cannot be restored exactly fails at save time, not at resume time.
"""
from __future__ import annotations

import csv
import dataclasses
import importlib
import io as _io
import json
import math
import os
import platform
import secrets
import subprocess
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = [
    "CheckpointError",
    "CHECKPOINT_VERSION",
    "SCHEMA_VERSION",
    "UNITS",
    "schema_record",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "write_npz",
    "write_timeseries_csv",
    "read_timeseries_csv",
    "write_trajectory",
    "git_revision",
    "package_versions",
    "encode_tree",
    "decode_tree",
    "save_checkpoint",
    "load_checkpoint",
    "load_positions",
    "load_final_positions",
    "load_final_strain",
    "make_summary",
    "OUTPUT_FILES",
]

#: Bumped when the checkpoint layout changes; older checkpoints are refused.
CHECKPOINT_VERSION = 1

#: Names of the files of an output directory.
OUTPUT_FILES = {
    "trajectory": "trajectory.npz",
    "timeseries": "timeseries.csv",
    "metadata": "metadata.json",
    "summary": "summary.json",
    "checkpoint": "checkpoint.npz",
    "gsd": "trajectory.gsd",
}

#: Version of the layout of the run outputs (``trajectory.npz``, ``metadata.json``,
#: ``summary.json``, ``trajectory.gsd``). Bumped when a field is renamed, removed or changes
#: meaning; adding a field does not bump it. A file without ``schema_version`` is version 0
#: (written before the record existed; same fields otherwise).
SCHEMA_VERSION = 1

#: The unit system of every output (package docstring; paper section 2): a quantity is
#: the number stored times its unit. Viscosities are relative to the solvent's.
UNITS: dict[str, str] = {
    "length": "a (sphere radius)",
    "time": "1/gdot (so time = strain)",
    "strain": "-",
    "velocity": "gdot a",
    "angular_velocity": "gdot",
    "force": "6 pi eta_s a^2 gdot",
    "torque": "6 pi eta_s a^3 gdot",
    "viscosity": "eta_s (relative viscosity, eq. 7)",
    "wall_time": "s",
}

#: Fields of ``trajectory.npz`` with their shapes and units (T samples, N particles).
TRAJECTORY_FIELDS: dict[str, str] = {
    "t": "(T,) sampling strain [-]",
    "box": "(2,) cell size (h_x, h_y) [a]",
    "offsets": "(T,) Lees-Edwards offset delta of the image layer at +h_y, "
               "in [-h_x/2, h_x/2) [a]",
    "positions": "(T, N, 2) centres wrapped into [0, h_x) x [0, h_y) [a]",
    "velocities": "(T, N, 2) translational velocities [gdot a]",
    "omega": "(T, N) angular velocities about z [gdot]",
    "eta": "(T,) relative viscosity, eq. (7) [-]",
    "schema_version": "() int, SCHEMA_VERSION",
    "schema": "() str, JSON of schema_record('trajectory')",
}

#: Fields of ``summary.json`` with units (see :func:`make_summary`).
SUMMARY_FIELDS: dict[str, str] = {
    "eta_mean": "time-averaged relative viscosity over strain >= T_e [-]",
    "eta_std_error": "its sub-average standard error [-]",
    "eta_block_size": "samples per block of the sub-average method [-]",
    "eta_error_converged": "whether the sub-average error reached its plateau",
    "eta_samples": "samples in the average [-]",
    "eta_hydro_mean": "mean stresslet part of eq. (7) [-]",
    "eta_interparticle_mean": "mean interparticle-force part of eq. (7) [-]",
    "min_gap": "smallest surface gap over all samples [a]",
    "overlaps": "largest number of overlapping pairs in a sample [-]",
    "near_contacts_max": "largest number of pairs with gap < 0.01 a in a sample [-]",
    "samples": "number of samples [-]",
    "steps": "integrator steps [-]",
    "wall_s": "wall time, resumed segments included [s]",
    "equilibration": "T_e [strain]",
    "start_strain": "strain of the initial state [-]",
    "final_strain": "strain of the last sample [-]",
    "complete": "the run reached its duration",
}

#: Fields of ``metadata.json`` with units.
METADATA_FIELDS: dict[str, str] = {
    "scene": "the scene, TOML layout (lengths [a], strains [-], shear_rate [1/s])",
    "scene_hash": "sha256 of the scene fields that determine the trajectory",
    "wall_s": "wall time so far [s]",
    "final_strain": "strain of the engine state [-]",
    "steps": "integrator steps [-]",
    "samples": "number of samples written [-]",
}


def schema_record(kind: str) -> dict:
    """The schema/units record written into each output of ``kind``.

    Args:
        kind: "trajectory" (``trajectory.npz``), "metadata", "summary" or "gsd".

    Returns:
        ``{"schema": "sdrepro.<kind>", "schema_version": SCHEMA_VERSION, "units": UNITS,
        "fields": {...}}``; the metadata record also lists the ``timeseries.csv``
        columns of every observer (``fields.timeseries``), from the observers'
        own declarations (:mod:`sdrepro.observers`).
    """
    fields = {"trajectory": TRAJECTORY_FIELDS, "summary": SUMMARY_FIELDS,
              "metadata": METADATA_FIELDS, "gsd": None}
    if kind not in fields:
        raise ValueError(f"kind: {kind!r} is not one of {sorted(fields)}")
    record: dict[str, Any] = {"schema": f"sdrepro.{kind}", "schema_version": SCHEMA_VERSION,
                              "units": dict(UNITS)}
    if kind == "gsd":
        from sdrepro.gsd_io import GSD_FIELDS

        record["fields"] = dict(GSD_FIELDS)
    elif kind == "metadata":
        from sdrepro.observers import OBSERVERS, StrainObserver

        ts = dict(StrainObserver.columns)
        for cls in OBSERVERS.values():
            ts.update(cls.columns)
        record["fields"] = {**fields[kind], "timeseries": ts}
    else:
        record["fields"] = dict(fields[kind])
    return record


#: Top-level packages whose dataclasses a checkpoint may rebuild (import on load).
TRUSTED_MODULES: tuple[str, ...] = ("sdrepro",)


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt, of another version or of another scene."""


# ---------------------------------------------------------------------------
# atomic writes
# ---------------------------------------------------------------------------


def temp_path_for(path: str | Path) -> tuple[int, Path]:
    """Create an empty, unique temporary file beside ``path``; returns ``(fd, tmp_path)``.

    Opened with mode 0666 so that the kernel applies the user's umask (as for
    any file made by ``open()``); ``tempfile.mkstemp`` would give 0600.
    """
    path = Path(path)
    for _ in range(100):
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"{path.parent}: cannot create a unique temporary file")


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same dir + ``os.replace``).

    The file gets mode 0666 less the umask, like a file made by ``open()``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = temp_path_for(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically (non-finite floats as strings)."""
    return atomic_write_text(path, json.dumps(_json_safe(obj), indent=2, sort_keys=True) + "\n")


def _json_safe(obj):
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return obj


def write_npz(path: str | Path, arrays: Mapping[str, np.ndarray]) -> Path:
    """Save arrays to an uncompressed ``.npz`` atomically."""
    buf = _io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------
# trajectory and time series
# ---------------------------------------------------------------------------


def write_timeseries_csv(path: str | Path, columns: Mapping[str, np.ndarray]) -> Path:
    """Write equal-length columns as CSV (header row; floats with ``repr`` precision).

    Raises:
        ValueError: columns of different lengths.
    """
    names = list(columns)
    cols = [np.asarray(columns[k]) for k in names]
    lengths = {len(c) for c in cols}
    if len(lengths) > 1:
        raise ValueError(f"columns: lengths differ {dict(zip(names, map(len, cols)))}")
    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for row in zip(*cols):
        writer.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else int(v)
                         if isinstance(v, (int, np.integer)) else v for v in row])
    return atomic_write_text(path, buf.getvalue())


def read_timeseries_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_timeseries_csv` into float64 columns."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names = rows[0]
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64).reshape(-1,
                                                                                         len(names))
    return {k: data[:, c] for c, k in enumerate(names)}


def write_trajectory(path: str | Path, t: np.ndarray, arrays: Mapping[str, np.ndarray],
                     box: tuple[float, float], offsets: np.ndarray | None = None) -> Path:
    """Write the trajectory ``.npz`` in the layout ``sdrepro.analysis.trajectory`` reads.

    Args:
        path: the ``.npz`` file.
        t: (T,) sampling strains [-].
        arrays: per-sample arrays (``positions`` (T, N, 2), ``velocities``,
            ``omega``, ``eta`` (T,), ...).
        box: ``(h_x, h_y)`` cell size [a].
        offsets: (T,) Lees-Edwards offsets delta [a] of the image layer at +h_y.

    Also stores ``schema_version`` and ``schema`` (the JSON of
    :func:`schema_record` ("trajectory"), units and fields).
    """
    out = {"t": np.asarray(t, dtype=np.float64), "box": np.asarray(box, dtype=np.float64),
           "schema_version": np.int64(SCHEMA_VERSION),
           "schema": np.str_(json.dumps(schema_record("trajectory"), sort_keys=True))}
    if offsets is not None:
        out["offsets"] = np.asarray(offsets, dtype=np.float64)
    for k, v in arrays.items():
        if k in out:
            raise ValueError(f"arrays: {k!r} clashes with a reserved trajectory name")
        out[k] = v
    return write_npz(path, out)


# ---------------------------------------------------------------------------
# provenance
# ---------------------------------------------------------------------------


def git_revision(start: str | Path | None = None) -> str:
    """``git describe --always --dirty`` of the package's repository, or "unknown"."""
    where = Path(start) if start is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"], cwd=where,
                             capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict[str, str]:
    """Versions of Python, sdrepro and its numerical dependencies."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    from importlib import metadata

    for name in ("sdrepro", "numpy", "scipy", "numba", "tqdm", "gsd"):
        try:
            out[name] = getattr(importlib.import_module(name), "__version__", None) \
                or metadata.version(name)
        except (ImportError, metadata.PackageNotFoundError):
            out[name] = "not installed"
    return out


# ---------------------------------------------------------------------------
# generic, exact encoding of engine state
# ---------------------------------------------------------------------------


def encode_tree(obj: Any, arrays: dict[str, np.ndarray], prefix: str = "a") -> Any:
    """Encode ``obj`` as JSON-able data, moving arrays into ``arrays`` (bitwise).

    Accepted: None, bool, int, float (incl. inf/nan, exact via ``repr``), str,
    NumPy scalars and arrays, tuple, list, dict with str keys, frozen
    dataclasses defined in ``sdrepro``, and ``numpy.random.Generator``.

    Raises:
        TypeError: anything else (so a state that cannot be restored exactly
            fails when it is saved).
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, np.integer)) and not isinstance(obj, bool):
        return {"__int__": str(int(obj))}
    if isinstance(obj, (float, np.floating)):
        return {"__float__": repr(float(obj))}
    if isinstance(obj, np.ndarray):
        key = f"{prefix}{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode_tree(v, arrays, prefix) for v in obj]}
    if isinstance(obj, list):
        return [encode_tree(v, arrays, prefix) for v in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"checkpoint: dict keys must be strings, got {list(obj)[:3]}")
        return {"__dict__": {k: encode_tree(v, arrays, prefix) for k, v in obj.items()}}
    if isinstance(obj, np.random.Generator):
        bg = obj.bit_generator
        return {"__rng__": type(bg).__name__, "state": encode_tree(bg.state, arrays, prefix)}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        cls = type(obj)
        if cls.__module__.split(".")[0] not in TRUSTED_MODULES:
            raise TypeError(f"checkpoint: dataclass {cls.__module__}.{cls.__qualname__} is not "
                            "from sdrepro; it cannot be restored safely")
        return {"__dataclass__": f"{cls.__module__}:{cls.__qualname__}",
                "fields": {f.name: encode_tree(getattr(obj, f.name), arrays, prefix)
                           for f in dataclasses.fields(obj) if f.init}}
    raise TypeError(f"checkpoint: cannot store a {type(obj).__module__}.{type(obj).__qualname__} "
                    "exactly; keep engine state to arrays, scalars, tuples and sdrepro dataclasses")


def decode_tree(data: Any, arrays: Mapping[str, np.ndarray]) -> Any:
    """Inverse of :func:`encode_tree`."""
    if data is None or isinstance(data, (bool, str)):
        return data
    if isinstance(data, list):
        return [decode_tree(v, arrays) for v in data]
    if not isinstance(data, dict):
        raise CheckpointError(f"checkpoint: unexpected encoded value {data!r}")
    if "__int__" in data:
        return int(data["__int__"])
    if "__float__" in data:
        return float(data["__float__"])
    if "__array__" in data:
        return np.array(arrays[data["__array__"]], copy=True)
    if "__tuple__" in data:
        return tuple(decode_tree(v, arrays) for v in data["__tuple__"])
    if "__dict__" in data:
        return {k: decode_tree(v, arrays) for k, v in data["__dict__"].items()}
    if "__rng__" in data:
        bg_cls = getattr(np.random, data["__rng__"])
        bg = bg_cls()
        bg.state = decode_tree(data["state"], arrays)
        return np.random.Generator(bg)
    if "__dataclass__" in data:
        module, qualname = data["__dataclass__"].split(":")
        if module.split(".")[0] not in TRUSTED_MODULES:
            raise CheckpointError(f"checkpoint: refusing to build {module}:{qualname}")
        cls: Any = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
        return cls(**{k: decode_tree(v, arrays) for k, v in data["fields"].items()})
    raise CheckpointError(f"checkpoint: unknown encoding {sorted(data)}")


def save_checkpoint(path: str | Path, *, scene, state, observers: list,
                    extra: Mapping | None = None) -> Path:
    """Write a checkpoint atomically.

    Args:
        path: the ``.npz`` file.
        scene: the :class:`sdrepro.scene.Scene` (its hash is stored and checked on load).
        state: the engine state (``sdrepro.engine.SDState``; see :func:`encode_tree`).
        observers: the run's observers; their buffers are stored.
        extra: small JSON-able bookkeeping (wall time so far, step counters, ...).
    """
    arrays: dict[str, np.ndarray] = {}
    header = {
        "version": CHECKPOINT_VERSION,
        "scene_hash": scene.hash(),
        "scene": scene.to_dict(),
        "state": encode_tree(state, arrays, "s"),
        "observers": {},
        "extra": _json_safe(dict(extra or {})),
    }
    for obs in observers:
        names = {}
        for k, v in obs.state_dict().items():
            key = f"o{len(arrays)}"
            arrays[key] = np.asarray(v)
            names[k] = key
        header["observers"][obs.name] = names
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    return write_npz(path, arrays)


def load_checkpoint(path: str | Path, scene, observers: list) -> tuple[Any, dict]:
    """Read a checkpoint of ``scene``, restoring the observers' buffers in place.

    Returns:
        ``(state, extra)``: the engine state and the bookkeeping dict.

    Raises:
        CheckpointError: missing or unreadable file, another layout version,
            another scene (hash differs; the message names the fields that
            differ), or observers that do not match.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"--resume: no checkpoint at {path}; "
                              "run without --resume to start afresh")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        header = json.loads(arrays.pop("header").tobytes().decode("utf-8"))
    except Exception as exc:  # noqa: BLE001 - any failure here means a bad file
        raise CheckpointError(f"--resume: cannot read the checkpoint {path} ({exc}); "
                              "delete it and rerun without --resume") from None
    if header.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"--resume: checkpoint {path} has layout version "
                              f"{header.get('version')}, "
                              f"this sdrepro writes {CHECKPOINT_VERSION}; rerun without --resume")
    if header["scene_hash"] != scene.hash():
        diffs = _dict_diff(header["scene"], scene.to_dict())
        diffs = [d for d in diffs if d.split(":")[0] not in ("name", "duration", "equilibration")]
        raise CheckpointError(
            f"--resume: the checkpoint in {path.parent} is from a different scene (hash "
            f"{header['scene_hash'][:12]} vs {scene.hash()[:12]}; "
            f"differs in: {', '.join(diffs) or '?'}); "
            "resume with the scene and --set options of the original run, or use a new --out")
    saved = header["observers"]
    if set(saved) != {o.name for o in observers}:
        raise CheckpointError(f"--resume: checkpoint observers {sorted(saved)} differ from the "
                              "scene's "
                              f"{sorted(o.name for o in observers)}; use a new --out")
    for obs in observers:
        obs.load_state_dict({k: arrays[key] for k, key in saved[obs.name].items()})
    state = decode_tree(header["state"], arrays)
    return state, header.get("extra", {})


def _dict_diff(a: Mapping, b: Mapping, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        path = f"{prefix}{k}"
        va, vb = a.get(k, "<absent>"), b.get(k, "<absent>")
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += _dict_diff(va, vb, path + ".")
        elif va != vb:
            out.append(f"{path}: {va!r} -> {vb!r}")
    return out


# ---------------------------------------------------------------------------
# initial positions from files and runs
# ---------------------------------------------------------------------------


def load_positions(path: str | Path, n: int | None = None) -> np.ndarray:
    """Initial positions for ``particles.init = "file"``.

    Args:
        path: an ``.npz`` holding ``positions`` (N, 2), or a text file of N rows
            "x y" [a].
        n: expected number of particles (``particles.n``), checked if given.

    Returns:
        (N, 2) float64 centres [a].

    Raises:
        SceneError: naming ``particles.path`` (or ``particles.n``) and the fix.
    """
    from sdrepro.scene import SceneError

    p = Path(path)
    if not p.is_file():
        raise SceneError("particles.path", f"no such file {p}",
                         "give an .npz with 'positions' or a text file")
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            if "positions" not in z.files:
                raise SceneError("particles.path", f"{p} has no 'positions' array",
                                 "save it as positions=...")
            x = np.array(z["positions"], dtype=np.float64)
    else:
        try:
            x = np.loadtxt(p, dtype=np.float64, ndmin=2)
        except ValueError as exc:
            raise SceneError("particles.path", f"cannot read {p} ({exc})",
                             "write N rows of 'x y'") from None
    if x.ndim != 2 or x.shape[1] != 2:
        raise SceneError("particles.path", f"positions in {p} have shape {x.shape}", "need (N, 2)")
    _check_n(x, n, p)
    return x


def _final_sample(run_dir: str | Path):
    from sdrepro.scene import SceneError

    p = Path(run_dir)
    traj = p / OUTPUT_FILES["trajectory"]
    if not traj.is_file():
        raise SceneError("particles.path", f"{p} holds no {OUTPUT_FILES['trajectory']}",
                         "point to the --out directory of a run that observed positions")
    with np.load(traj, allow_pickle=False) as z:
        if "positions" not in z.files or len(z["positions"]) == 0:
            raise SceneError("particles.path", f"{traj} has no positions",
                             "the source run must declare the \"positions\" observer")
        return np.array(z["positions"][-1], dtype=np.float64), float(z["t"][-1]), traj


def load_final_positions(run_dir: str | Path, n: int | None = None) -> np.ndarray:
    """Positions (N, 2) [a] of the last sample of another run (``particles.init = "run"``).

    Args:
        run_dir: the ``--out`` directory of a run whose scene observed "positions".
        n: expected number of particles, checked if given.

    The positions are wrapped into the primary cell at that run's final strain
    (:func:`load_final_strain`); the Lees-Edwards offset there is
    ``final_strain * h`` (mod h), which a continuation may want to keep.

    Raises:
        SceneError: naming ``particles.path`` (or ``particles.n``) and the fix.
    """
    x, _, traj = _final_sample(run_dir)
    _check_n(x, n, traj)
    return x


def load_final_strain(run_dir: str | Path) -> float:
    """Strain [-] of the last sample of another run (see :func:`load_final_positions`)."""
    return _final_sample(run_dir)[1]


def _check_n(x: np.ndarray, n: int | None, source) -> None:
    from sdrepro.scene import SceneError

    if not np.all(np.isfinite(x)):
        raise SceneError("particles.path", f"{source} has non-finite positions",
                         "give finite (x, y)")
    if n is not None and len(x) != n:
        raise SceneError("particles.n", f"is {n} but {source} holds {len(x)} particles",
                         f"set particles.n = {len(x)} (and the same phi_a as the source)")


# ---------------------------------------------------------------------------
# summary
# ---------------------------------------------------------------------------


def make_summary(strain: np.ndarray, columns: Mapping[str, np.ndarray], *, equilibration: float,
                 steps: int, wall_s: float, complete: bool, min_blocks: int = 16) -> dict:
    """The ``summary.json`` content of a run.

    Args:
        strain: (T,) sampling strains.
        columns: scalar series of the observers (``eta``, ``min_gap``, ``n_overlap``, ...).
        equilibration: T_e [strain]; eta is averaged over samples with strain >= T_e
            (paper section 2).
        steps: integrator steps taken.
        wall_s: wall time of the run, resumed segments included [s].
        complete: True when the run reached its duration.
        min_blocks: passed to :func:`sdrepro.observers.block_average_detail`.

    Returns:
        Dict with ``eta_mean``, ``eta_std_error``, ``eta_block_size``,
        ``eta_error_converged``, ``eta_samples``, ``eta_hydro_mean``,
        ``eta_interparticle_mean`` (None without the viscosity observer),
        ``min_gap``, ``overlaps`` (largest number of overlapping pairs in any
        sample; None without the gaps observer), ``samples``, ``steps``,
        ``wall_s``, ``equilibration``, ``complete``, and the schema record
        (``schema``, ``schema_version``, ``units``, ``fields``; :func:`schema_record`).
    """
    from sdrepro.observers import block_average_detail

    strain = np.asarray(strain, dtype=np.float64)
    out: dict[str, Any] = {**schema_record("summary"),
                           "samples": int(strain.size), "steps": int(steps),
                           "wall_s": float(wall_s),
                           "equilibration": float(equilibration), "complete": bool(complete),
                           "final_strain": float(strain[-1]) if strain.size else 0.0}
    keep = strain >= equilibration - 1e-12
    for key in ("eta", "eta_hydro", "eta_interparticle"):
        out[f"{key}_mean"] = None
    out.update(eta_std_error=None, eta_block_size=None, eta_error_converged=None, eta_samples=0)
    if "eta" in columns and np.any(keep):
        res = block_average_detail(np.asarray(columns["eta"])[keep], min_blocks)
        out.update(eta_mean=res.mean, eta_std_error=res.std_error, eta_block_size=res.block_size,
                   eta_error_converged=res.converged, eta_samples=int(np.count_nonzero(keep)))
        for key in ("eta_hydro", "eta_interparticle"):
            if key in columns:
                out[f"{key}_mean"] = float(np.mean(np.asarray(columns[key])[keep]))
    def extreme(key, fn, cast):
        col = columns.get(key)
        return cast(fn(col)) if col is not None and len(col) else None

    out["min_gap"] = extreme("min_gap", np.min, float)
    out["overlaps"] = extreme("n_overlap", np.max, int)
    out["near_contacts_max"] = extreme("n_near_contact", np.max, int)
    return out
