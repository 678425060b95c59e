"""Plain-data states of the observables, and the checks every ``from_state`` makes.

Every observable of :mod:`analysis` has ``state() -> dict`` and the classmethod
``from_state(state)``.  A state holds plain data only: str, int, float, bool, None,
lists, dicts with str keys, and numpy arrays of numbers; it has a ``"version"`` key,
so a checkpoint is data that this version reads exactly or refuses, never an object
that runs code when loaded.  :func:`read_state` is the one check of a state's version
and keys; it raises :class:`StateError`, whose text is one line naming the key.
"""

from __future__ import annotations

import numpy as np

from granlmp.errors import InputError


class StateError(InputError):
    """A state that this version cannot read; ``str()`` is one line naming the key."""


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


def read_state(state, kind: str, version: int, fields: dict) -> dict:
    """Check a state's version and the type of each of its keys; return the state.

    Parameters
    ----------
    state : object
        What ``from_state`` was given.
    kind : str
        The observable's name, for the messages.
    version : int
        The only version this code reads.
    fields : dict
        Key -> type or tuple of types (``float`` admits an int, ``int`` refuses a bool,
        ``np.ndarray`` a numeric array, ``type(None)`` null).

    Raises
    ------
    StateError
        Not a dict, a version other than ``version``, a missing key, a key of another type.
    """
    read_fields(state, kind, {"version": int})
    if state["version"] != version:
        raise StateError(f"{kind} state: key 'version' is {state['version']!r}, this version reads only {version}")
    return read_fields(state, kind, fields)


def read_fields(state, kind: str, fields: dict) -> dict:
    """As :func:`read_state`, without the version (a part of a state: a list's item)."""
    if not isinstance(state, dict):
        raise StateError(f"{kind} state: expected a dict, got {type(state).__name__}")
    for key, types in fields.items():
        if key not in state:
            raise StateError(f"{kind} state: missing key {key!r}")
        if not _matches(state[key], types):
            raise StateError(f"{kind} state: key {key!r} is {type(state[key]).__name__}, "
                             f"expected {_type_name(types)}")
    return state


def state_array(state: dict, kind: str, key: str, dtype, shape: tuple) -> np.ndarray:
    """A copy of ``state[key]`` as ``dtype``, checked against ``shape`` (None: any length)."""
    value = np.array(state[key], dtype=dtype)
    if value.ndim != len(shape) or any(s is not None and s != v for s, v in zip(shape, value.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise StateError(f"{kind} state: key {key!r} has shape {value.shape}, expected {want}")
    return value


def check_tag(tag):
    """A run's tag as plain data: an int (a seed) or a str; anything else is refused."""
    if isinstance(tag, np.integer):
        return int(tag)
    if isinstance(tag, bool) or not isinstance(tag, (int, str)):
        raise StateError(f"a run's tag must be an int or a str, got {type(tag).__name__}")
    return tag


def read_tags(state: dict, kind: str, key: str) -> list:
    """``state[key]``: a list of tags (ints or strs)."""
    tags = state[key]
    if not isinstance(tags, list) or any(isinstance(t, bool) or not isinstance(t, (int, str)) for t in tags):
        raise StateError(f"{kind} state: key {key!r} must be a list of ints or strs")
    return list(tags)
