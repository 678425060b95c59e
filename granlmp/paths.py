"""Where the project's bundled inputs live (the repository's ``inputs/`` folder), and how
a path that must be a small regular file is read (:func:`read_regular_text`).

The wheel ships that folder as the package data of ``granlmp_inputs`` (``scenes/**/*.toml``,
``lammps/heated_box.in``; pyproject.toml maps the package to ``inputs/``).  Run from a
checkout (an editable install, or the source tree on PYTHONPATH) the inputs are those of
the same tree as the code, ``inputs/`` beside ``granlmp/``; installed, they are found with
:mod:`importlib.resources`, and copied to a temporary directory when the package is not
on a file system (a zip), since LAMMPS and the scene reader need real paths.
"""

from __future__ import annotations

import atexit
import importlib.resources
import os
import shutil
import stat
import tempfile
from pathlib import Path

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
    with open(fd, "rb") as fh:
        raw = fh.read(limit + 1) if info.st_size <= limit else b""
    if info.st_size > limit or len(raw) > limit:
        raise ValueError(f"larger than {limit} bytes; allowed <= {limit}")
    try:
        return raw.decode()
    except UnicodeDecodeError:
        raise ValueError("not text (binary: not UTF-8)") from None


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
