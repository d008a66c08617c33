"""GSD trajectories (HOOMD schema) of sdrepro runs, for freud, OVITO, MDAnalysis and HOOMD.

A run with the ``positions`` observer writes ``trajectory.gsd`` beside
``trajectory.npz`` (:mod:`sdrepro.io`): one frame per sample, appended as the
run goes (:func:`append`), or converted afterwards by
``sdrepro export RUN --gsd`` (:func:`export_run`). The file is a standard GSD
file (``gsd.hoomd.open(path)`` reads it) with application ``sdrepro <version>``
and the HOOMD schema 1.4 (single-precision floats), the schema HOOMD-blue
v2-v4 and gsd < 5 write, so that older readers open it too (tested here with
gsd 5.0.1 and freud 3.4.0).

Units: lengths in sphere radii a (so ``particles/diameter`` = 2), time in
1/gdot (time = strain), velocities in gdot a, angular velocities in gdot,
viscosities relative to the solvent's (:data:`sdrepro.io.UNITS`).

Geometry (HOOMD's box convention, the one freud and OVITO use): the box is
``[L_x, L_y, L_z, xy, xz, yz] = [h_x, h_y, 0, delta/h_y, 0, 0]`` with
``configuration/dimensions = 2``: lattice vectors ``a1 = (L_x, 0)`` and
``a2 = (xy L_y, L_y) = (delta, h_y)``. sdrepro's Lees-Edwards cell
(:mod:`sdrepro.box`, docs/theory.md section 6) has lattice vectors
``(h_x, 0)`` and ``(delta, h_y)``, the image layer at ``+h_y`` shifted by
``+delta`` in x (``delta = strain * h_y`` wrapped into ``[-h_x/2, h_x/2)``),
so the tilt is ``xy = +delta / h_y`` and both describe the same periodic
lattice. HOOMD's box is centred on the origin and a point is inside it when
its fractional coordinates ``s2 = y/L_y + 1/2`` and
``s1 = (x - xy y)/L_x + 1/2`` lie in ``[0, 1)``; sdrepro's primary cell is
``[0, h_x) x [0, h_y)``. A sample's positions ``p`` (``trajectory.npz``) are
therefore written as ``r = p - (h_x/2, h_y/2)`` mapped into the tilted box by
whole lattice vectors (:func:`hoomd_positions`): the two differ by the centre
shift plus a lattice vector, so every minimum-image separation is the same.
``particles/position`` is float32 (the HOOMD schema): the float64 values,
kept in ``log/particles/sdrepro/position``, rounded, and moved at most one
float32 ulp inwards where the rounding lands on an upper box edge. Positions
lie in the z = 0 plane.

Frame contents (:data:`GSD_FIELDS`): the box, N, one type "A", diameter 2,
positions, velocities (with the ``velocities`` observer), and as logged
quantities (``log/...``) the angular velocities, the Lees-Edwards offset in
float64, and every scalar column of ``timeseries.csv`` (strain, eta and its
parts, min_gap, counts, step sizes), each as a (1,) float64 array. The engine
does not integrate orientations (a sphere's orientation does not enter the
dynamics), so none are written. Frame 0 also carries ``log/sdrepro/schema``,
the JSON of :func:`sdrepro.io.schema_record` ("gsd") as uint8 bytes
(``gsd.hoomd`` hands frame 0's value to every frame that lacks it).

Appending: the run driver calls :func:`append` after every checkpoint with
all samples so far; it counts the frames already in the file and appends only
the new ones. It checks the file first: frame count not above the number of
samples, the last frame's ``log/sdrepro/strain`` and float64 positions
present and bitwise equal to that sample's. When the check fails (more
frames than samples, a file of another run, a file torn by a kill during an
append), the file is rebuilt from the samples atomically (temporary file +
``os.replace``) and the run goes on appending to it. After Ctrl-C the partial
write may hold samples past the last checkpoint; a resumed run recomputes
them bitwise, so at its next write they are a prefix again and only the
frames after them are appended. ``trajectory.npz`` stays the authoritative
record: ``sdrepro export RUN --gsd`` rebuilds the GSD file from it at any time.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["GSD_FIELDS", "HOOMD_SCHEMA_VERSION", "append", "export_run", "hoomd_positions",
           "make_frame", "read_schema"]

#: The HOOMD schema version written (gsd >= 1.x readers accept 1.x; 2.0 needs gsd >= 5).
HOOMD_SCHEMA_VERSION = (1, 4)

#: The chunks of a frame with shapes and units (N particles).
GSD_FIELDS: dict[str, str] = {
    "configuration/step": "sample index k (0, 1, ...); the strain is log/sdrepro/strain",
    "configuration/dimensions": "2",
    "configuration/box": "[h_x, h_y, 0, delta/h_y, 0, 0] [a] (HOOMD box, tilt xy = delta/h_y)",
    "particles/N": "number of particles",
    "particles/types": '["A"]',
    "particles/typeid": "(N,) 0",
    "particles/diameter": "(N,) 2 [a] (radius a = 1)",
    "particles/position": "(N, 3) float32 centres in the HOOMD box, z = 0 [a]",
    "particles/velocity": "(N, 3) float32 translational velocities, z = 0 [gdot a] "
                          "(velocities observer)",
    "log/particles/sdrepro/position": "(N, 3) float64, particles/position exactly [a]",
    "log/particles/sdrepro/omega": "(N,) float64 angular velocities about z [gdot] "
                                   "(velocities observer)",
    "log/sdrepro/lees_edwards_offset": "(1,) float64 delta in [-h_x/2, h_x/2) [a]",
    "log/sdrepro/<column>": "(1,) float64 each scalar column of timeseries.csv: strain [-], "
                            "eta, eta_hydro, eta_interparticle [-], min_gap [a], "
                            "n_near_contact, n_overlap, step [-], dt_last, dt_mean [strain]",
    "log/sdrepro/schema": "frame 0 only: uint8 bytes of the JSON schema record",
}

#: The log key whose bitwise equality marks a frame as the sample it claims to be.
_STRAIN_KEY = "sdrepro/strain"


def _gsd():
    import gsd.fl
    import gsd.hoomd

    return gsd


def hoomd_positions(positions: np.ndarray, hx: float, hy: float, delta: float) -> np.ndarray:
    """sdrepro positions mapped into the HOOMD box of tilt ``xy = delta / hy`` (module docstring).

    Args:
        positions: (N, 2) centres [a] (any image).
        hx, hy: cell size [a].
        delta: Lees-Edwards offset of the image layer at +hy [a].

    Returns:
        (N, 3) float64 with z = 0: ``p - (hx/2, hy/2)`` shifted by whole lattice
        vectors ``(hx, 0)``, ``(delta, hy)`` so that both fractional coordinates
        lie in ``[-1/2, 1/2)``.
    """
    p = np.asarray(positions, dtype=np.float64)
    x = p[:, 0] - 0.5 * hx
    y = p[:, 1] - 0.5 * hy
    n2 = np.floor(y / hy + 0.5)
    y = y - n2 * hy
    x = x - n2 * delta
    n1 = np.floor((x - (delta / hy) * y) / hx + 0.5)
    x = x - n1 * hx
    return np.column_stack([x, y, np.zeros_like(x)])


def _float32_inside(r: np.ndarray, hx: float, hy: float, xy: float) -> np.ndarray:
    """``r`` as float32, nudged by at most one float32 ulp where rounding lands on an upper edge."""
    r32 = r.astype(np.float32)
    top = np.float32(0.5 * hy)
    r32[:, 1] = np.where(r32[:, 1] >= top, np.nextafter(top, np.float32(-np.inf)), r32[:, 1])
    for _ in range(4):
        s1 = (r32[:, 0].astype(np.float64) - xy * r32[:, 1].astype(np.float64)) / hx
        hi = s1 >= 0.5
        lo = s1 < -0.5
        if not (hi.any() or lo.any()):
            break
        r32[hi, 0] = np.nextafter(r32[hi, 0], np.float32(-np.inf))
        r32[lo, 0] = np.nextafter(r32[lo, 0], np.float32(np.inf))
    return r32


def make_frame(k: int, box: tuple[float, float], delta: float, positions: np.ndarray, *,
               velocities: np.ndarray | None = None, omega: np.ndarray | None = None,
               scalars: Mapping[str, float] | None = None, schema: bool = False):
    """One ``gsd.hoomd.Frame`` of sample ``k`` (fields of :data:`GSD_FIELDS`).

    Args:
        k: sample index (``configuration/step``).
        box: ``(hx, hy)`` [a].
        delta: Lees-Edwards offset [a].
        positions: (N, 2) centres [a].
        velocities: (N, 2) [gdot a] or None.
        omega: (N,) [gdot] or None.
        scalars: the sample's scalar columns (``strain`` among them), logged
            as ``log/sdrepro/<name>``; ``strain`` is written last.
        schema: add ``log/sdrepro/schema`` (frame 0).
    """
    gsd = _gsd()
    hx, hy = float(box[0]), float(box[1])
    xy = float(delta) / hy
    r = hoomd_positions(positions, hx, hy, float(delta))
    n = len(r)
    frame = gsd.hoomd.Frame()
    frame.configuration.step = int(k)
    frame.configuration.dimensions = 2
    frame.configuration.box = [hx, hy, 0.0, xy, 0.0, 0.0]
    frame.particles.N = n
    frame.particles.types = ["A"]
    frame.particles.typeid = np.zeros(n, dtype=np.uint32)
    frame.particles.diameter = np.full(n, 2.0, dtype=np.float32)
    frame.particles.position = _float32_inside(r, hx, hy, xy)
    frame.log["particles/sdrepro/position"] = r
    if velocities is not None:
        v = np.asarray(velocities, dtype=np.float64)
        frame.particles.velocity = np.column_stack([v, np.zeros(n)]).astype(np.float32)
    if omega is not None:
        frame.log["particles/sdrepro/omega"] = np.asarray(omega, dtype=np.float64).reshape(n)
    frame.log["sdrepro/lees_edwards_offset"] = np.array([float(delta)], dtype=np.float64)
    if schema:
        from sdrepro.io import schema_record

        text = json.dumps(schema_record("gsd"), sort_keys=True).encode("utf-8")
        frame.log["sdrepro/schema"] = np.frombuffer(text, dtype=np.uint8).copy()
    scalars = dict(scalars or {})
    strain = scalars.pop("strain", None)
    for name, value in scalars.items():
        frame.log[f"sdrepro/{name}"] = np.array([float(value)], dtype=np.float64)
    if strain is not None:  # last: its presence marks a frame whose chunks were all written
        frame.log[_STRAIN_KEY] = np.array([float(strain)], dtype=np.float64)
    return frame


def _frames(t, arrays, columns, box, offsets, start):
    """Frames ``start .. T-1`` of the samples."""
    positions = np.asarray(arrays["positions"], dtype=np.float64)
    vel = arrays.get("velocities")
    om = arrays.get("omega")
    vel = None if vel is None or np.size(vel) == 0 else np.asarray(vel, dtype=np.float64)
    om = None if om is None or np.size(om) == 0 else np.asarray(om, dtype=np.float64)
    cols = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
    cols["strain"] = np.asarray(t, dtype=np.float64)
    for k in range(start, len(t)):
        yield make_frame(k, box, float(offsets[k]), positions[k],
                         velocities=None if vel is None else vel[k],
                         omega=None if om is None else om[k],
                         scalars={name: c[k] for name, c in cols.items()}, schema=(k == 0))


def _frames_in_file(path: Path, t: np.ndarray, positions: np.ndarray, box, offsets) -> int | None:
    """Frames of ``path`` that are the first samples, or None when it must be rebuilt.

    The last frame must hold its strain chunk, bitwise equal to that sample's
    strain, and its float64 positions must equal the sample's bitwise.
    """
    gsd = _gsd()
    try:
        with gsd.fl.open(str(path), "r") as fl:
            if fl.schema != "hoomd":
                return None
            m = fl.nframes
            if m == 0:
                return 0
            if m > len(t):
                return None
            for name in (_STRAIN_KEY, "particles/sdrepro/position"):
                if not fl.chunk_exists(frame=m - 1, name="log/" + name):
                    return None
            last = fl.read_chunk(frame=m - 1, name="log/" + _STRAIN_KEY)
            r = fl.read_chunk(frame=m - 1, name="log/particles/sdrepro/position")
            want = hoomd_positions(positions[m - 1], float(box[0]), float(box[1]),
                                   float(offsets[m - 1]))
            if last.shape != (1,) or last[0] != t[m - 1] or not np.array_equal(r, want):
                return None
            return m
    except Exception:  # noqa: BLE001 - any unreadable file is rebuilt from the samples
        return None


def _open_new(path: Path):
    gsd = _gsd()
    from sdrepro import __version__

    fl = gsd.fl.open(str(path), "w", application=f"sdrepro {__version__}", schema="hoomd",
                     schema_version=list(HOOMD_SCHEMA_VERSION))
    return gsd.hoomd.HOOMDTrajectory(fl)


def _rebuild(path: Path, frames) -> None:
    from sdrepro.io import temp_path_for

    fd, tmp = temp_path_for(path)  # mode 0666 less the umask; gsd keeps it on truncation
    os.close(fd)
    try:
        traj = _open_new(tmp)
        try:
            for frame in frames:
                traj.append(frame)
        finally:
            traj.close()
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def append(path: str | Path, t: np.ndarray, arrays: Mapping[str, np.ndarray],
           columns: Mapping[str, np.ndarray], box: tuple[float, float],
           offsets: np.ndarray | None = None) -> int:
    """Bring ``path`` up to date with the samples: append the frames it lacks (idempotent).

    Args:
        path: the ``.gsd`` file (created if absent).
        t: (T,) sampling strains [-], all samples of the run so far.
        arrays: per-sample arrays as in ``trajectory.npz`` (``positions``
            (T, N, 2) [a]; optional ``velocities`` (T, N, 2), ``omega`` (T, N)).
        columns: the scalar columns of ``timeseries.csv`` ((T,) each).
        box: ``(hx, hy)`` [a].
        offsets: (T,) Lees-Edwards offsets [a] (as in ``trajectory.npz``);
            None: ``strain * hy`` wrapped (:meth:`sdrepro.box.LeesEdwardsBox.offset`).

    Returns:
        The number of frames written: 0 when the file was up to date (or there
        are no positions, then nothing is written), T after a rebuild.

    The file is checked first (module docstring) and rebuilt atomically from
    the samples when its frames are not a prefix of them.
    """
    path = Path(path)
    t = np.asarray(t, dtype=np.float64)
    pos = arrays.get("positions")
    if pos is None or len(t) == 0 or np.ndim(pos) != 3:
        return 0
    if len(pos) != len(t):
        raise ValueError(f"arrays: positions has {len(pos)} samples, t has {len(t)}")
    for name, col in columns.items():
        if len(col) != len(t):
            raise ValueError(f"columns: {name!r} has {len(col)} samples, t has {len(t)}")
    if offsets is None:
        from sdrepro.box import LeesEdwardsBox

        le = LeesEdwardsBox(float(box[0]), float(box[1]))
        offsets = np.array([le.offset(s) for s in t])
    have = (_frames_in_file(path, t, np.asarray(pos, dtype=np.float64), box, offsets)
            if path.exists() else None)
    if have is None:
        path.parent.mkdir(parents=True, exist_ok=True)
        _rebuild(path, _frames(t, arrays, columns, box, offsets, 0))
        return len(t)
    if have == len(t):
        return 0
    gsd = _gsd()
    traj = gsd.hoomd.HOOMDTrajectory(gsd.fl.open(str(path), "r+"))
    try:
        for frame in _frames(t, arrays, columns, box, offsets, have):
            traj.append(frame)
        traj.flush()
    finally:
        traj.close()
    return len(t) - have


def export_run(run_dir: str | Path, out: str | Path | None = None) -> tuple[Path, int]:
    """Write (or bring up to date) the GSD trajectory of an existing run folder.

    Args:
        run_dir: an ``sdrepro run --out`` directory with ``trajectory.npz``
            (with positions) and ``timeseries.csv``.
        out: the ``.gsd`` file; default ``run_dir/trajectory.gsd``.

    Returns:
        ``(path, frames)``: the file and its number of frames.

    Raises:
        ValueError: naming ``RUN`` when the folder holds no trajectory with positions.
    """
    from sdrepro import io as sio

    run_dir = Path(run_dir)
    traj = run_dir / sio.OUTPUT_FILES["trajectory"]
    if not traj.is_file():
        raise ValueError(f"RUN: {run_dir} holds no {traj.name}; give the --out directory of "
                         "an sdrepro run")
    with np.load(traj, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    if "positions" not in arrays or np.ndim(arrays["positions"]) != 3 or len(arrays["t"]) == 0:
        raise ValueError(f"RUN: {traj} has no positions; the run's scene must declare the "
                         "\"positions\" observer")
    csv = run_dir / sio.OUTPUT_FILES["timeseries"]
    columns = sio.read_timeseries_csv(csv) if csv.is_file() else {}
    columns = {k: v for k, v in columns.items() if len(v) == len(arrays["t"])}
    box = tuple(float(v) for v in np.asarray(arrays["box"]).reshape(-1)[:2])
    path = Path(out) if out is not None else run_dir / sio.OUTPUT_FILES["gsd"]
    append(path, arrays["t"], arrays, columns, box, arrays.get("offsets"))
    with _gsd().fl.open(str(path), "r") as fl:
        return path, int(fl.nframes)


def read_schema(path: str | Path) -> dict:
    """The schema record (``log/sdrepro/schema``, frame 0) of a GSD file written here."""
    with _gsd().fl.open(str(path), "r") as fl:
        raw = fl.read_chunk(frame=0, name="log/sdrepro/schema")
    return json.loads(bytes(raw).decode("utf-8"))
