"""The LAMMPS plugin of granlmp: ``inputs/lammps/fix_wall_tally.cpp`` built once per user, then loaded.

It defines three styles.  ``fix wall/tally`` sums, inside LAMMPS, the kicks B - A the
reflecting walls give to the disks: the energy the heated wall injects, its hits, the
momentum the far wall receives (all and middle half) and that of the side walls (the
source says exactly what).  ``fix flight/tally`` (with ``measure.mean_free_path``) finds
each disk's events, contact onsets and wall kicks, step by step, and sums the free flights
between them per bin of their start x (count, lengths, squared lengths) and the
collisions.  With them the engine writes no event dump.  ``compute stress/xline`` is compute stress/cartesian's collisional P_xx(x) from a copy of
the pair style's neighbor list (stress/cartesian builds one of its own at every call);
the engine uses it in every run.

:func:`wall_tally_library` compiles the source with the C++ compiler (``$CXX``, else
``g++``, else ``c++``) against the headers the LAMMPS wheel ships
(``site-packages/lammps/include/lammps``) and the ``mpi.h`` of the mpich wheel, into a
per-user cache (``$XDG_CACHE_HOME/granlmp/plugins``, default ``~/.cache/granlmp/plugins``),
named by the LAMMPS version and the SHA-256 of the source and the compiler flags.  The
library is written under a temporary name in the cache directory and renamed into place,
so concurrent runs (or the ranks of one run) never load a half-written file; a cached
library is used as it is.  :func:`register` adds the two styles to one LAMMPS instance
(through the library's ``granlmp_register_wall_tally``: LAMMPS's own ``plugin load``
keeps one plugin list per process and ignores a second load, so a second instance in the
same process would lack the style).  A plain ``lmp`` run loads the same library with
``plugin load FILE``.

When it cannot be built (no compiler, no headers, a compiler error),
:func:`wall_tally_library` raises :class:`PluginUnavailable` with one line saying why;
the engine then tallies the walls and the flights from the event dumps and takes P_xx
from compute stress/cartesian (docs/lammps_engine.md, "The wall-tally plugin").
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from granlmp.errors import RunFailure
from granlmp.paths import LAMMPS_INPUTS

SOURCE = LAMMPS_INPUTS / "fix_wall_tally.cpp"
#: The fix style the library defines.
FIX_STYLE = "wall/tally"
#: Compiler flags (part of the cache key).
CXXFLAGS = ("-O2", "-std=c++17", "-shared", "-fPIC")
#: What the fallback costs, for the one-line notice (docs/lammps_engine.md, "Performance").
FALLBACK_COST = ("the wall tallies and free flights come from the per-step event dumps and P_xx from compute "
                 "stress/cartesian instead, about 2x slower (2.5-3x with the mean free path)")

_registered: dict[str, ctypes.CDLL] = {}


class PluginUnavailable(RunFailure):
    """The wall-tally plugin cannot be built here; the message says why, in one line."""


def cache_dir() -> Path:
    """The per-user directory of built plugins: ``$XDG_CACHE_HOME/granlmp/plugins`` (default ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "granlmp" / "plugins"


def compiler() -> str | None:
    """The C++ compiler: ``$CXX`` when set (None if it is not found), else g++ or c++ on PATH."""
    chosen = os.environ.get("CXX")
    if chosen:
        return shutil.which(chosen)
    return shutil.which("g++") or shutil.which("c++")


def include_dirs() -> list[Path]:
    """The LAMMPS wheel's headers and the directory of the mpich wheel's ``mpi.h``.

    Raises PluginUnavailable naming the one that is missing.
    """
    spec = importlib.util.find_spec("lammps")
    if spec is None or spec.origin is None:
        raise PluginUnavailable("the LAMMPS Python module is not installed")
    lammps_inc = Path(spec.origin).parent / "include" / "lammps"
    if not (lammps_inc / "fix.h").is_file():
        raise PluginUnavailable(f"the LAMMPS wheel has no C++ headers ({lammps_inc / 'fix.h'} missing)")
    return [lammps_inc, _mpi_include()]


def _mpi_include() -> Path:
    try:
        dist = importlib.metadata.distribution("mpich")
    except importlib.metadata.PackageNotFoundError:
        dist = None
    for f in (dist.files or ()) if dist is not None else ():
        if str(f).endswith("include/mpi.h"):
            return Path(dist.locate_file(f)).resolve().parent
    raise PluginUnavailable("mpi.h of the mpich wheel not found (pip install mpich)")


def lammps_version() -> str:
    """The installed LAMMPS wheel's version (``2025.7.22.4.0``), the cache key's first part; ``unknown`` without one."""
    try:
        return importlib.metadata.version("lammps")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def library_name(version: int | str) -> str:
    """The cached library's file name for LAMMPS ``version``: version and SHA-256 of source and flags."""
    digest = hashlib.sha256(SOURCE.read_bytes() + " ".join(CXXFLAGS).encode()).hexdigest()[:16]
    return f"fix_wall_tally-{version}-{digest}.so"


def wall_tally_library(version: int | str) -> Path:
    """The built plugin for LAMMPS ``version`` (:func:`lammps_version`), compiled into the cache if missing.

    Raises
    ------
    PluginUnavailable
        one line: no compiler, no headers, or the compiler's first error line.
    """
    target = cache_dir() / library_name(version)
    if target.is_file():
        return target
    cxx = compiler()
    if cxx is None:
        raise PluginUnavailable(f"no C++ compiler ({os.environ.get('CXX') or 'g++ or c++'} not found)")
    includes = include_dirs()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    except OSError as err:
        raise PluginUnavailable(f"cannot write to the plugin cache {target.parent} ({err.strerror})") from None
    os.close(fd)
    cmd = [cxx, *CXXFLAGS, *(f"-I{d}" for d in includes), str(SOURCE), "-o", tmp]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if done.returncode != 0:
            if target.is_file():  # another process built it meanwhile
                return target
            lines = [ln for ln in done.stderr.splitlines() if "error" in ln] or done.stderr.splitlines() or ["?"]
            raise PluginUnavailable(f"{Path(cxx).name} failed on {SOURCE.name}: {lines[0].strip()}")
        os.replace(tmp, target)  # atomic: a reader sees no file or the whole one
    except (OSError, subprocess.TimeoutExpired) as err:
        raise PluginUnavailable(f"{Path(cxx).name} could not run ({err})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


def register(lmp, library: Path) -> None:
    """Add ``fix wall/tally``, ``fix flight/tally`` and ``compute stress/xline`` to the LAMMPS instance ``lmp`` (a ``lammps.lammps``).

    The library resolves its LAMMPS and MPI symbols from those already loaded into the
    process (liblammps is loaded with RTLD_GLOBAL by the lammps module, libmpi by
    :func:`granlmp.lammps.loader.load_lammps`).
    """
    lib = _registered.get(str(library))
    if lib is None:
        try:
            lib = ctypes.CDLL(str(library))
        except OSError as err:
            raise PluginUnavailable(f"cannot load {library.name} ({err})") from None
        lib.granlmp_register_wall_tally.argtypes = [ctypes.c_void_p]
        lib.granlmp_register_wall_tally.restype = ctypes.c_int
        _registered[str(library)] = lib
    lib.granlmp_register_wall_tally(lmp.lmp)


def fallback_notice(reason: str) -> str:
    """The one line a run prints when it tallies the walls (and flights) without the plugin."""
    return f"lammps: wall-tally plugin unavailable ({reason}); {FALLBACK_COST}"
