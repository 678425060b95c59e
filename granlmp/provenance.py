"""Provenance of a run: where the code came from, the versions it ran with, who ran it.

:func:`provenance` is what ``manifest.json`` holds beside the engine and the scene's hash
(and every report repeats for the runs it reads): the granlmp version and, from a git
checkout, its commit and whether the tree was dirty; the versions of Python and of the
libraries the engines use; the command line or API call, the host and the user.
"""

from __future__ import annotations

import getpass
import importlib.metadata
import platform
import shlex
import socket
import subprocess
import sys
from pathlib import Path

from granlmp import __version__

#: distributions whose versions a run records (None when not installed)
DISTRIBUTIONS = ("numpy", "scipy", "numba", "pandas", "lammps", "mpich", "MDAnalysis", "matplotlib")
#: seconds ``git`` may take to answer (a slow network file system must not hold a run up)
GIT_TIMEOUT_S = 5.0


def _version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def source_revision(package_dir: Path | None = None) -> dict:
    """``{"git_commit", "git_dirty"}`` of the checkout the package was imported from, or
    ``{"git_commit": None, "git_dirty": None}`` for an installed wheel (no checkout) or no git."""
    here = Path(package_dir or Path(__file__).resolve().parent)
    top = here.parent
    if not (top / ".git").exists():
        return {"git_commit": None, "git_dirty": None}
    try:
        commit = subprocess.run(["git", "-C", str(top), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=GIT_TIMEOUT_S)
        status = subprocess.run(["git", "-C", str(top), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=GIT_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired):
        return {"git_commit": None, "git_dirty": None}
    if commit.returncode != 0:
        return {"git_commit": None, "git_dirty": None}
    return {"git_commit": commit.stdout.strip(), "git_dirty": bool(status.stdout.strip()) if status.returncode == 0
            else None}


def provenance(call: str | None = None) -> dict:
    """What a run records of how it was made; ``call`` is the API call, default the command line."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):
        user = None
    return {"granlmp_version": __version__, **source_revision(),
            "python": platform.python_version(), "platform": platform.platform(),
            "versions": {name: _version(name) for name in DISTRIBUTIONS},
            "command": call if call is not None else shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
            "host": socket.gethostname(), "user": user}
