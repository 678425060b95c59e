"""Checkpoints as data: a plain-data state to a checksummed ``.npz`` file and back.

A run directory is data that users copy and share, so its checkpoint must not run
code when loaded (a pickle does).  A checkpoint here is an uncompressed numpy
``.npz`` archive, read with ``allow_pickle=False``, of

* ``header``: JSON (as uint8 bytes) with ``format``, ``format_version``, the ``engine``
  that wrote it, its checkpoint ``version``, ``scene_sha256`` (of the scene the run
  runs, :func:`scene_digest`) and ``payload_sha256``, the SHA-256 of the payload;
* ``tree``: JSON (as uint8 bytes) of the state, in which every numpy array is the
  object ``{"__array__": "a<k>"}`` and every non-finite float ``{"__float__": "nan"}``
  (``"inf"``, ``"-inf"``), so the JSON is strict;
* ``a0``, ``a1``, ...: the arrays.

The payload's checksum covers the tree and, in order, each array's name, dtype,
shape and bytes.  A state is plain data only: str, int, float, bool, None, lists,
dicts with str keys, numpy arrays of numbers (:mod:`granlmp.analysis.measure.state`); Python ints of
any size are kept exactly by JSON.  The file is written to a temporary name and
renamed into place, so a checkpoint is whole or absent.  :func:`read_checkpoint`
refuses a file that is not such an archive, is truncated or corrupt, fails its
checksum, or was written by another engine, checkpoint version or scene, with a
:class:`CheckpointError` whose text is one line naming the file.  Before anything is
inflated, the members' sizes are read from the zip's central directory and each array's
declared shape from its header, and refused past a bound (:func:`checkpoint_bound`, from
the scene; at most twice the file's size otherwise, as an uncompressed archive is); the
JSON tree's nesting is bounded too (:data:`granlmp.paths.MAX_NESTING`).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
from pathlib import Path

from granlmp.errors import InputError
from granlmp.paths import MAX_NESTING, nesting_depth
from granlmp.scene import memory_plan

import numpy as np

FORMAT = "granlmp checkpoint"
FORMAT_VERSION = 1
_ARRAY, _FLOAT = "__array__", "__float__"
_SPECIAL = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}
#: :func:`checkpoint_bound`: this many times what the scene's run holds in memory, plus a margin [bytes]
BOUND_FACTOR, BOUND_MARGIN = 4, 16 << 20


class CheckpointError(InputError):
    """A checkpoint that cannot be used; ``str()`` is one line naming the file."""


def scene_digest(scene) -> str:
    """SHA-256 (hex) of a scene's TOML text: a checkpoint belongs to the scene it ran."""
    return hashlib.sha256(scene.to_toml().encode()).hexdigest()


def checkpoint_bound(scene) -> int:
    """The most a checkpoint of ``scene`` may inflate to [bytes]: BOUND_FACTOR times the memory the
    scene's run allocates (:func:`granlmp.scene.memory_plan`: disks, box, rows, bins, histograms;
    a state holds a part of it), plus BOUND_MARGIN."""
    return int(BOUND_FACTOR * sum(units * per for units, per, _ in memory_plan(scene).values())) + BOUND_MARGIN


def _flatten(value, arrays: dict, where: str):
    """The JSON tree of a plain-data state; its arrays moved to ``arrays``."""
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: dict key {key!r} is not a str")
            if key in (_ARRAY, _FLOAT):
                raise TypeError(f"{where}: dict key {key!r} is reserved")
            out[key] = _flatten(item, arrays, f"{where}.{key}")
        return out
    if isinstance(value, list):
        return [_flatten(item, arrays, f"{where}[{k}]") for k, item in enumerate(value)]
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"{where}: array of dtype {value.dtype} is not plain data")
        name = f"a{len(arrays)}"
        arrays[name] = np.ascontiguousarray(value)
        return {_ARRAY: name}
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        value = float(value)
        if math.isfinite(value):
            return value
        return {_FLOAT: "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
    raise TypeError(f"{where}: {type(value).__name__} is not plain data")


def _unflatten(value, arrays: dict):
    if isinstance(value, dict):
        if set(value) == {_ARRAY}:
            return arrays[value[_ARRAY]]
        if set(value) == {_FLOAT}:
            return _SPECIAL[value[_FLOAT]]
        return {key: _unflatten(item, arrays) for key, item in value.items()}
    if isinstance(value, list):
        return [_unflatten(item, arrays) for item in value]
    return value


def _digest(tree: bytes, arrays: dict) -> str:
    h = hashlib.sha256(tree)
    for name in sorted(arrays, key=lambda n: int(n[1:])):
        a = arrays[name]
        h.update(f"\n{name} {a.dtype.str} {a.shape}\n".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _bytes_array(text: str) -> np.ndarray:
    return np.frombuffer(text.encode(), dtype=np.uint8)


def write_checkpoint(path, state: dict, *, engine: str, version: int, scene_sha256: str) -> None:
    """Write ``state`` (plain data) to ``path`` atomically (a temporary file renamed into place).

    Raises
    ------
    TypeError
        The state holds something that is not plain data (the message names where).
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    tree = json.dumps(_flatten(state, arrays, "state"), allow_nan=False, separators=(",", ":"))
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "engine": engine, "version": version,
              "scene_sha256": scene_sha256, "payload_sha256": _digest(tree.encode(), arrays)}
    buf = io.BytesIO()
    np.savez(buf, header=_bytes_array(json.dumps(header)), tree=_bytes_array(tree), **arrays)
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise CheckpointError(f"{path}: is not a regular file; a checkpoint is written only as a new or a regular file")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # this process's (granlmp.rundir: _TEMPORARY)
    try:
        with open(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666), "wb") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _check_sizes(path: Path, max_bytes: int | None) -> None:
    """Refuse, before inflating anything, an archive whose members (the zip's central directory)
    or arrays (each member's .npy header) add up to more than ``max_bytes``."""
    try:
        on_disk = path.stat().st_size
        bound = max_bytes if max_bytes is not None else 2 * on_disk + (1 << 20)
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            total = sum(info.file_size for info in infos)
            if total > bound:
                big = max(infos, key=lambda info: info.file_size)
                raise CheckpointError(f"{path}: inflates to {total} bytes (member {big.filename}: {big.file_size}, "
                                      f"{on_disk} on disk); allowed <= {bound} bytes for this scene")
            for info in infos:
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read_header(fh)
                    declared = math.prod(shape) * dtype.itemsize
                if declared > info.file_size:
                    raise CheckpointError(f"{path}: member {info.filename} declares shape {shape} of {dtype} "
                                          f"({declared} bytes) in {info.file_size} bytes; allowed <= its size")
    except CheckpointError:
        raise
    except OSError as err:
        raise CheckpointError(f"{path}: cannot read: {err.strerror or err}") from None
    except Exception:  # not a zip, or a member that is not an .npy array: np.load, which reads the same, says which
        return


def _load(path: Path, max_bytes: int | None = None) -> tuple[dict, bytes, dict]:
    """Header, tree bytes and arrays of the archive; CheckpointError if it cannot be read."""
    _check_sizes(path, max_bytes)
    try:
        archive = np.load(path, allow_pickle=False)
    except OSError as err:
        raise CheckpointError(f"{path}: cannot read: {err}") from None
    except Exception as err:  # whatever a file that is not an archive makes the reader raise
        raise CheckpointError(f"{path}: not a checkpoint archive ({type(err).__name__}: {err})") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise CheckpointError(f"{path}: not a checkpoint archive (a single array)")
    with archive:
        try:
            arrays = {name: archive[name] for name in archive.files}
        except Exception as err:  # a truncated or corrupted member (zip CRC, short read, pickled data)
            raise CheckpointError(f"{path}: corrupt or truncated ({type(err).__name__}: {err})") from None
    for name in ("header", "tree"):
        if name not in arrays or arrays[name].dtype != np.uint8 or arrays[name].ndim != 1:
            raise CheckpointError(f"{path}: not a checkpoint archive (no {name})")
    try:
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (UnicodeDecodeError, ValueError) as err:
        raise CheckpointError(f"{path}: unreadable header ({err})") from None
    if not isinstance(header, dict):
        raise CheckpointError(f"{path}: unreadable header (not an object)")
    return header, arrays.pop("tree").tobytes(), arrays


def read_checkpoint(path, *, engine: str, version: int, scene_sha256: str | None = None,
                    max_bytes: int | None = None) -> dict:
    """The state written by :func:`write_checkpoint`, after checking format, engine, version,
    scene and checksum; arrays are numpy arrays, non-finite floats are floats again.

    ``max_bytes``: the most the archive may inflate to (:func:`checkpoint_bound` of the scene);
    default twice the file's size on disk (the archive is written uncompressed).

    Raises
    ------
    CheckpointError
        One line naming ``path`` and what is wrong.
    """
    path = Path(path)
    header, tree, arrays = _load(path, max_bytes)
    if header.get("format") != FORMAT or header.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: not a {FORMAT} of format version {FORMAT_VERSION} "
                              f"(format {header.get('format')!r}, version {header.get('format_version')!r})")
    if header.get("engine") != engine:
        raise CheckpointError(f"{path}: written by engine {header.get('engine')!r}, not {engine!r}")
    if header.get("version") != version:
        raise CheckpointError(f"{path}: checkpoint version {header.get('version')!r}, this version reads "
                              f"only {version}")
    if any(not (name[:1] == "a" and name[1:].isdigit()) for name in arrays):
        raise CheckpointError(f"{path}: not a checkpoint archive (unknown member)")
    if header.get("payload_sha256") != _digest(tree, arrays):
        raise CheckpointError(f"{path}: checksum mismatch (the file is corrupt)")
    if scene_sha256 is not None and header.get("scene_sha256") != scene_sha256:
        raise CheckpointError(f"{path}: written for another scene than scene.toml holds")
    try:
        text = tree.decode()
        depth = nesting_depth(text, "json")
        if depth > MAX_NESTING:
            raise CheckpointError(f"{path}: state nested {depth} deep; allowed <= {MAX_NESTING}")
        return _unflatten(json.loads(text), arrays)
    except (UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path}: unreadable state ({type(err).__name__}: {err})") from None
