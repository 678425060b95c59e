"""The checks of the engine's own plain-data states (:meth:`Simulation.snapshot`, :meth:`StopLoop.state`).

A state is a dict of plain data with a ``"version"`` key; :func:`read_state` checks its
version and the type of each key, :func:`state_array` one array's dtype and shape.  Both
raise :class:`SnapshotError`, whose text is one line naming the key (the same text as the
checks of the observables' states, so a refused checkpoint reads the same whichever part
refused it).  :func:`check_state` checks the kernels' arrays of a restored simulation:
indices in bounds, cell lists whole, the geometry and the time possible.
"""

from __future__ import annotations

import math

import numpy as np

from reference_sim import core


class SnapshotError(ValueError):
    """A state that this version of the engine cannot read; ``str()`` is one line naming the key."""


def _type_name(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    return " or ".join("array" if t is np.ndarray else "null" if t is type(None) else t.__name__
                       for t in types)


def _matches(value, types) -> bool:
    types = types if isinstance(types, tuple) else (types,)
    for t in types:
        if t is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return True
        if t is int and isinstance(value, int) and not isinstance(value, bool):
            return True
        if t is np.ndarray and isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
            return True
        if t not in (float, int, np.ndarray) and isinstance(value, t):
            return True
    return False


def _read_fields(state, kind: str, fields: dict) -> dict:
    if not isinstance(state, dict):
        raise SnapshotError(f"{kind} state: expected a dict, got {type(state).__name__}")
    for key, types in fields.items():
        if key not in state:
            raise SnapshotError(f"{kind} state: missing key {key!r}")
        if not _matches(state[key], types):
            raise SnapshotError(f"{kind} state: key {key!r} is {type(state[key]).__name__}, "
                                f"expected {_type_name(types)}")
    return state


def read_state(state, kind: str, version: int, fields: dict) -> dict:
    """Check a state's version and the type of each of its keys; return the state.

    ``fields``: key -> type or tuple of types (``float`` admits an int, ``int`` refuses a
    bool, ``np.ndarray`` a numeric array, ``type(None)`` null).  Raises SnapshotError for
    a non-dict, a version other than ``version``, a missing key, a key of another type.
    """
    _read_fields(state, kind, {"version": int})
    if state["version"] != version:
        raise SnapshotError(f"{kind} state: key 'version' is {state['version']!r}, "
                            f"this version reads only {version}")
    return _read_fields(state, kind, fields)


def state_array(state: dict, kind: str, key: str, dtype, shape: tuple) -> np.ndarray:
    """A copy of ``state[key]`` as ``dtype``, checked against ``shape`` (None: any length)."""
    value = np.array(state[key], dtype=dtype)
    if value.ndim != len(shape) or any(s is not None and s != v for s, v in zip(shape, value.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise SnapshotError(f"{kind} state: key {key!r} has shape {value.shape}, expected {want}")
    return value


# ----- the kernels' state: bounds and geometry ---------------------------------------------
def _refuse(kind: str, key: str, values: np.ndarray, ok: np.ndarray, allowed: str) -> None:
    """SnapshotError naming the first entry of ``values`` where ``ok`` is false, and the bound."""
    bad = np.flatnonzero(~np.asarray(ok))
    if bad.size:
        k = int(bad[0])
        more = f" (and {bad.size - 1} more)" if bad.size > 1 else ""
        raise SnapshotError(f"{kind} state: key {key!r} holds {np.asarray(values).flat[k].item()!r} at [{k}]"
                            f"{more}; allowed {allowed}")


def check_state(kind: str, st: dict, grid: tuple[int, int], tol: float) -> None:
    """Check the kernels' arrays ``st`` (numpy, the sizes already checked) before any kernel sees them.

    Every index against its bounds (cells, cell lists, partners, crossing directions, the
    random-number cursor), the cell lists walked (each disk once, in the cell it is in), the
    state finite, the time >= 0 with every clock at or before it and every pending event at
    or after it, centres inside the box and their cells and no two disks overlapping, by
    more than ``tol`` [length] (O(N): through the cell lists).  Raises SnapshotError.
    """
    n, (nx, ny) = len(st["rx"]), grid
    prm, acc, cnt = st["prm"], st["acc"], st["cnt"]
    _refuse(kind, "acc", acc, np.isfinite(acc), "finite values")
    t = float(acc[core.A_TIME])
    if not t >= 0.0:
        raise SnapshotError(f"{kind} state: key 'acc' [time] is {t!r}; allowed a finite time >= 0")
    for key in ("rx", "ry", "vx", "vy", "tloc", "fl_t0", "fl_x0", "fl_y0", "stress"):
        _refuse(kind, key, st[key], np.isfinite(st[key]), "finite values")
    vx, vy = st["vx"], st["vy"]
    with np.errstate(over="ignore"):
        _refuse(kind, "vx, vy", np.maximum(abs(vx), abs(vy)), np.isfinite(vx * vx + vy * vy),
                "speeds whose square is finite (< 1.3e154)")
    _refuse(kind, "tloc", st["tloc"], (st["tloc"] >= 0.0) & (st["tloc"] <= t), f"0 <= tloc <= time = {t!r}")
    _refuse(kind, "last_coll", st["last_coll"], st["last_coll"] <= t, f"-inf or <= time = {t!r}")
    for key in ("coll_t", "cross_t"):
        _refuse(kind, key, st[key], st[key] >= t, f"pending events at or after time = {t!r} (inf: none)")
    length, width, cell_x, cell_y = (float(prm[k]) for k in (core.P_LENGTH, core.P_WIDTH, core.P_CELL_X,
                                                                core.P_CELL_Y))
    x = st["rx"] + vx * (t - st["tloc"])
    y = st["ry"] + vy * (t - st["tloc"])
    _refuse(kind, "rx", x, (x >= 0.5 - tol) & (x <= length - 0.5 + tol),
            f"centres at time {t!r} in [0.5, {length - 0.5!r}] (L - d/2) within {tol:g}")
    _refuse(kind, "ry", y, (y >= 0.5 - tol) & (y <= width - 0.5 + tol),
            f"centres at time {t!r} in [0.5, {width - 0.5!r}] (W - d/2) within {tol:g}")
    cx, cy = st["cx"], st["cy"]
    _refuse(kind, "cx", cx, (cx >= 0) & (cx < nx), f"0 <= cx < {nx} (the scene's cells along x)")
    _refuse(kind, "cy", cy, (cy >= 0) & (cy < ny), f"0 <= cy < {ny} (the scene's cells along y)")
    _refuse(kind, "cx", cx, (x >= cx * cell_x - tol) & (x <= (cx + 1) * cell_x + tol),
            f"the cell of the disk's centre (cells {cell_x!r} wide) within {tol:g}")
    _refuse(kind, "cy", cy, (y >= cy * cell_y - tol) & (y <= (cy + 1) * cell_y + tol),
            f"the cell of the disk's centre (cells {cell_y!r} wide) within {tol:g}")
    for key in ("head", "nxt", "prv"):
        _refuse(kind, key, st[key], (st[key] >= -1) & (st[key] < n), f"-1 <= {key} < {n} (-1: none, else a disk)")
    p = st["partner"]
    _refuse(kind, "partner", p, ((p >= 0) & (p < n) & (p != np.arange(n))) | ((p >= -4) & (p <= -1))
            | (p == core.NO_PARTNER), f"another disk 0 <= partner < {n}, a wall -4 <= partner <= -1, "
            f"or {core.NO_PARTNER} (none)")
    d = st["cross_dir"]
    _refuse(kind, "cross_dir", d, ((d == -1) & (st["cross_t"] == np.inf)) | ((d == 0) & (cx < nx - 1))
            | ((d == 1) & (cx > 0)) | ((d == 2) & (cy < ny - 1)) | ((d == 3) & (cy > 0)),
            "0..3 towards a cell of the grid, or -1 with no crossing (cross_t = inf)")
    for key in ("count", "cnt"):
        _refuse(kind, key, st[key], st[key] >= 0, "counts >= 0")
    u = st["urand"]
    _refuse(kind, "urand", u, (u > 0.0) & (u <= 1.0), "uniforms in (0, 1]")
    if cnt[core.C_RNG] > len(u):
        raise SnapshotError(f"{kind} state: key 'cnt' [random-number cursor] is {int(cnt[core.C_RNG])}; "
                            f"allowed <= {len(u)} (the stored uniforms)")
    seen = np.zeros(n, dtype=np.int64)
    code, i, j, overlap = check_cells(st["rx"], st["ry"], vx, vy, st["tloc"], cx, cy, st["head"], st["nxt"],
                                      st["prv"], seen, t, ny, tol)
    if code == 1:
        raise SnapshotError(f"{kind} state: key 'head' lists disk {i} in cell {j}, whose cx, cy say cell "
                            f"{cx[i] * ny + cy[i]}; allowed each disk in its own cell's list")
    if code == 2:
        raise SnapshotError(f"{kind} state: key 'prv' of disk {i} (cell {j}) is {st['prv'][i]}, its list's "
                            "previous disk is another; allowed the reverse of 'nxt'")
    if code == 3:
        raise SnapshotError(f"{kind} state: key 'nxt' reaches disk {i} twice (cell {j}); allowed each disk "
                            "in one cell list once")
    if code == 4:
        raise SnapshotError(f"{kind} state: key 'head' lists {i} of the {j} disks; allowed every disk in one "
                            "cell list")
    if code == 5:
        raise SnapshotError(f"{kind} state: key 'rx' has disks {i} and {j} overlapping by {overlap:.3g} at "
                            f"time {t!r}; allowed at most {tol:g}")


@core.jit
def check_cells(rx, ry, vx, vy, tloc, cx, cy, head, nxt, prv, seen, t, ny, tol):
    """Walk the cell lists (indices already in bounds), then look for overlaps through them.

    Returns (code, i, j, overlap): 0 fine; 1 disk i in the list of cell j is not in that cell;
    2 its ``prv`` is not the list's previous disk; 3 disk i reached twice; 4 only i of the
    j disks listed; 5 disks i and j overlap by more than ``tol``.  The walk stops after N
    steps whatever the lists hold (``seen``: zeros, one per disk).
    """
    n = len(rx)
    listed = 0
    for c in range(len(head)):
        j = head[c]
        p = -1
        while j >= 0:
            if seen[j] != 0:
                return 3, j, c, 0.0
            seen[j] = 1
            listed += 1
            if cx[j] * ny + cy[j] != c:
                return 1, j, c, 0.0
            if prv[j] != p:
                return 2, j, c, 0.0
            p = j
            j = nxt[j]
    if listed != n:
        return 4, listed, n, 0.0
    nx = len(head) // ny
    for i in range(n):
        xi = rx[i] + vx[i] * (t - tloc[i])
        yi = ry[i] + vy[i] * (t - tloc[i])
        for gx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
            for gy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
                j = head[gx * ny + gy]
                while j >= 0:
                    if j > i:
                        dx = xi - (rx[j] + vx[j] * (t - tloc[j]))
                        dy = yi - (ry[j] + vy[j] * (t - tloc[j]))
                        d2 = dx * dx + dy * dy
                        if d2 < (1.0 - tol) * (1.0 - tol):
                            return 5, i, j, 1.0 - math.sqrt(d2)
                    j = nxt[j]
    return 0, -1, -1, 0.0
