"""MPI ranks that die with the process that launched them.

:func:`granlmp.lammps.launch.run_scene` starts ``mpiexec`` in a process group of its own (a
signal from the terminal reaches only the launcher, which asks the ranks to stop through
the file ``.stop``) with :func:`die_with_parent` as its pre-exec hook: on Linux the kernel
sends mpiexec SIGTERM when the launcher dies, even by SIGKILL, and mpiexec forwards it to
every rank, which stops at the end of its interval as for any SIGTERM (checkpoint written,
status ``interrupted``).  The ranks also watch the launcher themselves
(:func:`launcher_alive`, at the end of every interval, from :data:`LAUNCHER_ENV`) and stop
the same way when it is gone, and each rank asks for SIGTERM when its own parent (the MPI
proxy) dies (:func:`die_with_parent` again).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

#: Environment variable that names the launching process to the ranks: ``PID:START``,
#: START its start time in clock ticks since boot (``/proc/PID/stat`` field 22), so that a
#: later process given the same PID is not taken for it.
LAUNCHER_ENV = "GRANLMP_LAUNCHER"
#: prctl(2) option: the signal this process receives when its parent dies.
_PR_SET_PDEATHSIG = 1


def _start_time(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot; None if there is none (or no /proc)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read().decode(errors="replace")
    except OSError:
        return None
    # the command name (field 2) is in parentheses and may hold spaces: split after it
    fields = stat[stat.rfind(")") + 2:].split()
    return fields[19] if len(fields) > 19 else None


def launcher_token() -> str:
    """The value of :data:`LAUNCHER_ENV` that names this process."""
    pid = os.getpid()
    return f"{pid}:{_start_time(pid) or ''}"


def launcher_alive(token: str | None) -> bool:
    """False once the process named by ``token`` (:func:`launcher_token`) has ended; True without a token."""
    if not token:
        return True
    pid_text, _, start = token.partition(":")
    try:
        pid = int(pid_text)
    except ValueError:
        return True
    if start and os.path.exists("/proc/self/stat"):
        return _start_time(pid) == start
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def die_with_parent(parent_pid: int | None = None) -> None:
    """Ask the kernel for SIGTERM when this process's parent dies (Linux; elsewhere nothing).

    ``parent_pid``: the parent expected; if it has already died (reparented before the
    request took effect) this process sends itself SIGTERM at once.  Safe in a pre-exec hook
    (only async-signal-safe calls after the library is loaded).
    """
    if not sys.platform.startswith("linux"):
        return
    libc = _libc()
    if libc is not None:
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)


_LIBC = None


def _libc():
    global _LIBC
    if _LIBC is None and sys.platform.startswith("linux"):
        try:
            _LIBC = ctypes.CDLL(None, use_errno=True)
        except OSError:
            _LIBC = False
    return _LIBC or None


def mpiexec_pre_exec():
    """The pre-exec hook for mpiexec: SIGTERM to it when the launcher (this process) dies."""
    parent = os.getpid()
    _libc()  # loaded before the fork, not in the child

    def hook():
        die_with_parent(parent)
    return hook
