"""Where the project's bundled inputs live (the repository's ``inputs/`` folder), and how
a path that must be a small regular file is read (:func:`read_regular_text`), and how deep
a JSON or TOML text nests (:func:`nesting_depth`, bounded by :data:`MAX_NESTING`), and how an
output is written: atomically, never through a link (:func:`check_output_path`, :func:`write_text`).

The wheel ships that folder as the package data of ``granlmp_inputs`` (``scenes/**/*.toml``,
``lammps/heated_box.in``; pyproject.toml maps the package to ``inputs/``).  Run from a
checkout (an editable install, or the source tree on PYTHONPATH) the inputs are those of
the same tree as the code, ``inputs/`` beside ``granlmp/``; installed, they are found with
:mod:`importlib.resources`, and copied to a temporary directory when the package is not
on a file system (a zip), since LAMMPS and the scene reader need real paths.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.resources
import os
import re
import shutil
import stat
import tempfile
from pathlib import Path

import numpy as np

from granlmp.errors import InputError

INPUTS_PACKAGE = "granlmp_inputs"


def file_kind(mode: int) -> str:
    """What a file that is not a regular one is, from its ``st_mode``, in words ("a FIFO")."""
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
             (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link"))
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def read_regular_text(path: str | Path, limit: int) -> str:
    """The text of a regular file of at most ``limit`` bytes, checked before it is read.

    Raises ValueError (the reason, one line, without the path) when it is not a regular
    file (a directory, a device such as /dev/zero, a FIFO: opened without blocking), is
    larger than ``limit`` or is not UTF-8 text; OSError when it cannot be opened."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise ValueError(f"is {file_kind(info.st_mode)}, not a regular file")
    with open(fd, "rb") as fh:  # only what the file holds (and a byte more, if it grew), never the limit
        raw = fh.read(info.st_size + 1) if info.st_size <= limit else b""
    if info.st_size > limit or len(raw) > limit:
        raise ValueError(f"larger than {limit} bytes; allowed <= {limit}")
    try:
        return raw.decode()
    except UnicodeDecodeError:
        raise ValueError("not text (binary: not UTF-8)") from None


#: A temporary of :func:`_atomic_write` (and of the checkpoint's writer): ``.NAME.PID.tmp``
_TEMPORARY = re.compile(r"\..+\.([0-9]+)\.tmp")


def parse_float(text: str) -> float:
    """``float(text)`` without the underscores Python accepts between digits (``float("1_0")`` is 10.0):
    ValueError for them, as for any text that is not a number.  TOML's own ``1_0`` is TOML's grammar
    (tomllib reads it, and a scene may use it); a CSV cell or an option's value is not TOML."""
    if "_" in text:
        raise ValueError(f"{text[:40]!r} is not a number (no underscores between digits)")
    return float(text)


def file_sha256(path) -> str:
    """SHA-256 (hex) of a file's bytes, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


class PathError(InputError):
    """An input or output path that cannot be used: a run file that is not what the
    contract says (empty, binary, truncated, non-numeric), or an output that is not a
    regular file.  ``str(err)`` is one line naming the path; the command line exits 2."""


def check_output_path(path) -> Path:
    """``path`` as an output file: absent, or a regular file (never a device, a directory,
    a FIFO or a symbolic link, which a rename would replace); raise :class:`PathError`."""
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as err:
        raise PathError(f"{path}: {err.strerror}") from None
    if mode is not None and not stat.S_ISREG(mode):
        raise PathError(f"{path}: is {file_kind(mode)}; an output is written only as a new or a regular file")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise PathError(f"{path}: {parent} is not a directory")
    return path


def _atomic_write(path: Path, data: bytes | str) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place.

    The temporary file is named for this process (two writers never share one) and
    removed when the write fails (a full disk leaves no 0-byte ``.NAME.tmp``)."""
    path = check_output_path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    raw = data if isinstance(data, bytes) else data.encode()
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o666)
        with open(fd, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename in (None, str(tmp)):
            err.filename = str(path)  # name what was being written, not its temporary
        raise


def write_text(path, text: str) -> None:
    """A text file written atomically (see :func:`_atomic_write`)."""
    _atomic_write(Path(path), text)


def _materialise(node, dest: Path) -> Path:
    """Copy a resource tree to ``dest`` (a real directory) and return ``dest``."""
    dest.mkdir(exist_ok=True)
    for child in node.iterdir():
        if child.is_dir():
            _materialise(child, dest / child.name)
        elif not child.name.endswith((".py", ".pyc")):
            (dest / child.name).write_bytes(child.read_bytes())
    return dest


def inputs_dir() -> Path:
    """The directory of the bundled inputs (a real path)."""
    checkout = Path(__file__).resolve().parent.parent
    if (checkout / "pyproject.toml").is_file() and (checkout / "inputs" / "__init__.py").is_file():
        return checkout / "inputs"
    root = importlib.resources.files(INPUTS_PACKAGE)
    if isinstance(root, Path):
        return root
    tmp = Path(tempfile.mkdtemp(prefix="granlmp-inputs-"))
    atexit.register(shutil.rmtree, tmp, True)
    return _materialise(root, tmp)


INPUTS = inputs_dir()
SCENES_DIR = INPUTS / "scenes"
LAMMPS_INPUTS = INPUTS / "lammps"
#: The embedded default scene of ``granlmp validate``.
DEFAULT_SCENE = SCENES_DIR / "demo.toml"


def scene_path(name) -> Path:
    """``name`` as a scene file: the path itself when it exists or names a file, else the
    bundled scene of that name (``"demo"`` -> inputs/scenes/demo.toml, ``"fig2/r0.990"``)."""
    path = Path(name)
    if path.exists() or path.suffix:
        return path
    bundled = SCENES_DIR / f"{name}.toml"
    return bundled if bundled.is_file() else path


#: The deepest nesting of arrays and tables (objects) that a JSON or TOML file read by granlmp
#: may have: its own files nest a few levels deep; a parser recurses once per level.
MAX_NESTING = 64
_STRINGS = {"json": re.compile(r'"(?:[^"\\]|\\.)*"'),
            "toml": re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*')}


def nesting_depth(text: str, kind: str) -> int:
    """How deep the arrays and objects (inline tables) of a JSON (``kind`` "json") or TOML ("toml")
    text nest, its strings and comments left out: what a recursive parser would recurse."""
    stripped = _STRINGS[kind].sub("", text).encode("utf-8", "replace")
    raw = np.frombuffer(stripped, dtype=np.uint8)
    if not raw.size:
        return 0
    step = np.isin(raw, (ord("["), ord("{"))).astype(np.int64) - np.isin(raw, (ord("]"), ord("}")))
    return int(max(0, np.cumsum(step).max()))
