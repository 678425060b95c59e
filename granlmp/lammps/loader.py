"""Load the LAMMPS Python module on first use.

``import granlmp`` never imports LAMMPS; :func:`load_lammps` does, once.  The
PyPI ``lammps[mpi]`` wheel links ``liblammps.so`` against ``libmpi.so.12``
from the ``mpich`` wheel, which the dynamic loader does not find by itself, so
it is preloaded by absolute path with ``RTLD_GLOBAL`` first.

On a cluster, the environment variable :data:`MPI_LIBRARY_ENV` names another
``libmpi.so.12`` to preload instead: a site's MPI of the MPICH ABI (MPICH, Intel MPI,
Cray MPICH, MVAPICH), whose launcher and network the ranks then use; the value
``system`` preloads the ``libmpi.so.12`` that the dynamic loader finds
(``LD_LIBRARY_PATH``, after ``module load``).  An MPI of another ABI (Open MPI)
cannot stand in: build LAMMPS against it and run ``inputs/lammps/heated_box.in``
directly (docs/cluster.md).
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import os
import shutil
import sys
from pathlib import Path

from granlmp.errors import RunFailure

INSTALL_HINT = "pip install 'lammps[mpi]>=2025.7.22.4.0'"
#: Environment variable: the libmpi.so.12 to preload instead of the mpich wheel's (a path, or ``system``).
MPI_LIBRARY_ENV = "GRANLMP_MPI_LIBRARY"
#: The soname liblammps of the wheel needs (the MPICH ABI).
MPI_SONAME = "libmpi.so.12"

_module = None
_world: tuple[int, int] | None = None


class LammpsUnavailable(RunFailure, ImportError):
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


def mpi_library() -> tuple[str | None, str]:
    """The libmpi.so.12 to preload and where it comes from: (path or soname, what), path None for none.

    :data:`MPI_LIBRARY_ENV` when set (``system``: the soname, for the dynamic loader's
    search), else the mpich wheel's.
    """
    chosen = os.environ.get(MPI_LIBRARY_ENV, "").strip()
    if chosen == "system":
        return MPI_SONAME, f"{MPI_LIBRARY_ENV}=system"
    if chosen:
        return chosen, f"{MPI_LIBRARY_ENV}={chosen}"
    return mpich_library(), "the mpich wheel"


def mpi_world() -> tuple[int, int]:
    """(rank, size) of the MPI world LAMMPS runs in, as its probe instance saw it (after :func:`load_lammps`)."""
    if _world is None:
        load_lammps()
    return _world


def finalize_mpi() -> None:
    """MPI_Finalize, if MPI was started and is not finalized yet (one MPI rank's last call).

    Every rank of a run that ended well calls it before it exits: MPI_Finalize waits for all ranks, and
    Hydra's mpiexec kills the ranks still running (silently, exit status 0) when one exits
    without it, which would cut rank 0 off while it writes the run's outputs.
    """
    if _world is None:  # LAMMPS, hence MPI, never started here
        return
    try:
        lib = ctypes.CDLL(None)  # the libmpi preloaded with RTLD_GLOBAL
        initialized, finalized = ctypes.c_int(0), ctypes.c_int(0)
        lib.MPI_Initialized(ctypes.byref(initialized))
        lib.MPI_Finalized(ctypes.byref(finalized))
    except (OSError, AttributeError):  # no MPI symbols in this process
        return
    if initialized.value and not finalized.value:
        lib.MPI_Finalize()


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
    global _module, _world
    if _module is not None:
        return _module
    lib, origin = mpi_library()
    if lib is not None:
        try:
            ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        except OSError as err:
            fix = (f"unset {MPI_LIBRARY_ENV} or name an MPICH-ABI {MPI_SONAME}" if origin != "the mpich wheel"
                   else f"reinstall with {INSTALL_HINT}")
            raise LammpsUnavailable(f"cannot load {lib} ({origin}: {err}); {fix}") from None
    try:
        import lammps
    except (ImportError, OSError) as err:
        raise LammpsUnavailable(f"the LAMMPS Python module 'lammps' is not usable ({err}); "
                                f"install it with {INSTALL_HINT}") from None
    probe = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    try:
        _world = (probe.extract_setting("world_rank"), probe.extract_setting("world_size"))
        if not probe.has_package("GRANULAR"):
            raise LammpsUnavailable("this LAMMPS build lacks the GRANULAR package (pair_style granular); "
                                    f"install the PyPI build with {INSTALL_HINT}")
    finally:
        probe.close()
    _module = lammps
    return lammps
