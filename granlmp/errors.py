"""The package's one exception base and the exit status of each kind of failure.

Every error the project raises for a user derives from :class:`GranlmpError`; its
``str()`` is the one line the command line prints, and its class says the exit status
(``exit_status``) and the word before the message (``label``).  This module is the floor
of the house: it imports nothing, and every room (analysis included) may import it.
"""


class GranlmpError(Exception):
    """A failure the user can act on; ``str(err)`` is one line."""

    exit_status = 3
    label = "error"


class InputError(GranlmpError, ValueError):
    """Bad input: a scene key, an argument, a file or a path that cannot be used (exit 2)."""

    exit_status = 2


class RunFailure(GranlmpError, RuntimeError):
    """A run that stopped, could not start, or could not write (exit 3)."""

    label = "stopped"


class RunStopped(RunFailure):
    """A run that cannot go on (an engine's stop: watchdog, LAMMPS error, lost atoms,
    unreadable checkpoint); ``str(err)`` is one line naming the cause."""


class RunError(RunStopped):
    """An engine's stop; ``str(err)`` names the cause and, where one helps, the scene key to change."""


class RunDirRefused(RunFailure):
    """A run directory that cannot take this run now: locked by a live run, holding
    another run or files granlmp did not write, or not resumable; one line naming it."""

    label = "refused"


class NotComputedError(GranlmpError, RuntimeError):
    """A result read before any data was accumulated."""


def exit_status(err: BaseException) -> int:
    """The command line's exit status for ``err``: its class's, 130 for an interrupt."""
    if isinstance(err, KeyboardInterrupt):
        return 130
    return err.exit_status if isinstance(err, GranlmpError) else 3
