"""Where the project's bundled inputs live: the repository's ``inputs/`` folder.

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
import shutil
import tempfile
from pathlib import Path

INPUTS_PACKAGE = "granlmp_inputs"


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
