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

Under another launcher (``srun``, a site's ``mpiexec``) on several nodes the same holds
where it can: the launcher gets SIGTERM when this process dies and forwards it to the ranks
(srun and Hydra do), a rank's parent is its node's proxy (slurmstepd, hydra_pmi_proxy), and
only ranks on this host watch this process by its pid (a pid means nothing on another
host; :data:`LAUNCHER_ENV` names the host too).  A stop on one rank stops all.
:func:`declared_world` reads what the launcher says it started, for the check that the
ranks form one MPI world.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys

#: Environment variable that names the launching process to the ranks: ``PID:START:HOST``,
#: START its start time in clock ticks since boot (``/proc/PID/stat`` field 22), so that a
#: later process given the same PID is not taken for it, HOST the host it runs on.
LAUNCHER_ENV = "GRANLMP_LAUNCHER"
#: What launchers tell each process they start: (size variable, rank variable), first found
#: first: Open MPI's mpirun, the PMI of MPICH's Hydra, Intel MPI and srun --mpi=pmi2, then
#: srun's own step (srun --mpi=pmix or none sets no PMI_SIZE).
WORLD_ENV = (("OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK"), ("PMI_SIZE", "PMI_RANK"),
             ("SLURM_STEP_NUM_TASKS", "SLURM_PROCID"))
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
    return f"{pid}:{_start_time(pid) or ''}:{socket.gethostname()}"


def launcher_alive(token: str | None) -> bool:
    """False once the process named by ``token`` (:func:`launcher_token`) has ended; True without a
    token, or when it names a process of another host (which cannot be looked at from here)."""
    if not token:
        return True
    pid_text, _, rest = token.partition(":")
    start, _, host = rest.partition(":")
    if host and host != socket.gethostname():
        return True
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


def declared_world(environ=None) -> tuple[int | None, int | None, str]:
    """(size, rank, variable) that the launcher of this process declares (:data:`WORLD_ENV`),
    (None, None, '') when it declares none; an unreadable value counts as none."""
    env = os.environ if environ is None else environ
    for size_name, rank_name in WORLD_ENV:
        try:
            size = int(env[size_name])
        except (KeyError, ValueError):
            continue
        try:
            rank = int(env.get(rank_name, ""))
        except ValueError:
            rank = None
        return size, rank, f"{size_name}={size}"
    return None, None, ""
