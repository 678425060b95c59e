"""The checks of the engine's own plain-data states (:meth:`Simulation.snapshot`, :meth:`StopLoop.state`).

A state is a dict of plain data with a ``"version"`` key; :func:`read_state` checks its
version and the type of each key, :func:`state_array` one array's dtype and shape.  Both
raise :class:`SnapshotError`, whose text is one line naming the key (the same text as the
checks of the observables' states, so a refused checkpoint reads the same whichever part
refused it).
"""

from __future__ import annotations

import numpy as np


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
