"""Load the LAMMPS Python module on first use.

``import granlmp`` never imports LAMMPS; :func:`load_lammps` does, once.  The
PyPI ``lammps[mpi]`` wheel links ``liblammps.so`` against ``libmpi.so.12``
from the ``mpich`` wheel, which the dynamic loader does not find by itself, so
it is preloaded by absolute path with ``RTLD_GLOBAL`` first.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import shutil
import sys
from pathlib import Path

INSTALL_HINT = "pip install 'lammps[mpi]>=2025.7.22.4.0'"

_module = None


class LammpsUnavailable(ImportError):
    """LAMMPS or its GRANULAR package is missing; the message says how to install it."""


def mpich_library() -> str | None:
    """Absolute path of libmpi.so.12 from the mpich wheel, or None if it is not installed."""
    try:
        dist = importlib.metadata.distribution("mpich")
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        if str(f).endswith("libmpi.so.12"):
            return str(dist.locate_file(f).resolve())
    return None


def mpiexec_path() -> str:
    """The mpiexec of the mpich wheel (the one matching liblammps' MPI)."""
    candidate = Path(sys.executable).parent / "mpiexec"
    if candidate.exists():
        return str(candidate)
    found = shutil.which("mpiexec")
    if not found:
        raise LammpsUnavailable(f"mpiexec not found; it comes with the mpich wheel: {INSTALL_HINT}")
    return found


def load_lammps():
    """The ``lammps`` module, with GRANULAR checked.

    Raises
    ------
    LammpsUnavailable
        naming the package and the install command.
    """
    global _module
    if _module is not None:
        return _module
    lib = mpich_library()
    if lib is not None:
        try:
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        except OSError as err:
            raise LammpsUnavailable(f"cannot load {lib} from the mpich wheel ({err}); "
                                    f"reinstall with {INSTALL_HINT}") from None
    try:
        import lammps
    except (ImportError, OSError) as err:
        raise LammpsUnavailable(f"the LAMMPS Python module 'lammps' is not usable ({err}); "
                                f"install it with {INSTALL_HINT}") from None
    probe = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    try:
        if not probe.has_package("GRANULAR"):
            raise LammpsUnavailable("this LAMMPS build lacks the GRANULAR package (pair_style granular); "
                                    f"install the PyPI build with {INSTALL_HINT}")
    finally:
        probe.close()
    _module = lammps
    return lammps
