"""One scene into one run directory: the run as a function, and a finished run as an object.

:func:`run` is the one way a scene is run, from Python, the command line (``granlmp run``),
the workflows and the executors (local processes, Dask workers) alike.  It alone takes
the directory's lock, claims the directory, writes ``manifest.json``, chooses the engine
and resumes; the engines below it only write their outputs.  :func:`open_run` opens a
directory as a :class:`Run`: its manifest, summary, scene and profiles as a DataFrame.
"""

from __future__ import annotations

import contextlib
import errno
import os
import resource
from fnmatch import fnmatch
import shlex
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from granlmp import __version__
from granlmp.checkpoint import scene_digest
from granlmp.errors import RunDirRefused, RunFailure
from granlmp.provenance import provenance
from granlmp.rundir import (HEARTBEAT_SECONDS, MANIFEST_NAME, OWN_FILES, STOP_WITH_PARENT, PathError,
                            RunDir, check_output_path, file_sha256, now_text, read_csv_columns, write_json)
from granlmp.scene import Scene, SceneError, bytes_text, load_scene

ENGINES = ("reference", "lammps")
#: Output a run streams to disk [bytes]: per time-series row, and per disk and frame of
#: a trajectory (a text line of id, position, velocity); checked against the free space.
DISK_BYTES_PER_ROW, DISK_BYTES_PER_FRAME_DISK = 160, 100


@dataclass(frozen=True)
class Run:
    """A run directory: ``path``, and how the call that returned it ended.

    ``outcome`` is 'complete', 'interrupted' (stopped by a signal: continue with
    ``run(resume=True, out=path)``), 'reused' (it was complete already: nothing ran) or
    'opened' (:func:`open_run`).  The files are read when asked for.
    """

    path: Path
    outcome: str = "opened"

    @property
    def _dir(self) -> RunDir:
        return RunDir(self.path)

    @property
    def manifest(self) -> dict:
        """manifest.json: engine, scene_sha256, granlmp_version, created."""
        manifest = self._dir.read_manifest()
        if manifest is None:
            raise PathError(f"{self.path}: no manifest.json; not a run directory of granlmp")
        return manifest

    @property
    def summary(self) -> dict:
        """summary.json (README, "Run directory")."""
        return self._dir.read_summary()

    @property
    def status(self) -> str | None:
        """The summary's status: 'complete', 'interrupted', or None before there is one."""
        return self._dir.summary_status()

    @property
    def scene(self) -> Scene:
        """The fully resolved scene the run ran (scene.toml)."""
        return self._dir.read_scene()

    @property
    def engine(self) -> str:
        return self.manifest["engine"]

    @property
    def profiles(self):
        """profiles.csv as a pandas DataFrame: one row per bin in x, each value beside its ``_err``."""
        return _frame(read_csv_columns(self._dir.profiles_file))

    @property
    def timeseries(self):
        """timeseries.csv as a pandas DataFrame: one row per sample, equilibration included."""
        return _frame(read_csv_columns(self._dir.timeseries_file))


def _frame(columns: dict):
    import pandas  # only a reader of tables pays for pandas

    return pandas.DataFrame(columns)


def open_run(path, verify: bool = False) -> Run:
    """The run in ``path``; :class:`~granlmp.rundir.PathError` (one line) when it holds none.

    With ``verify``, the run must be complete and its outputs the ones it wrote
    (:func:`verify_run`): :class:`~granlmp.errors.RunDirRefused` (one line) otherwise."""
    path = Path(path)
    if not path.is_dir():
        raise PathError(f"{path}: {'is not a directory' if path.exists() else 'no such run directory'}")
    opened = Run(path)
    opened.manifest  # noqa: B018 (checked now, not at first use)
    if verify:
        verify_run(RunDir(path))
    return opened


#: what a verified run must hold among the files its manifest lists (an analysed dump has no time series)
VERIFIED_FILES = ("scene.toml", "summary.json", "profiles.csv")


def verify_run(rd: RunDir) -> dict:
    """Check a complete run's outputs against its manifest: complete (manifest and summary), every
    file the manifest lists (``files``) present, a regular file, with its SHA-256.  Returns the
    manifest; raises :class:`~granlmp.errors.RunDirRefused`, one line naming the file, otherwise."""
    manifest = rd.read_manifest()
    if manifest is None:
        raise RunDirRefused(f"{rd.path}: no manifest.json; not a run of granlmp run, nothing to verify")
    files = manifest.get("files")
    if manifest.get("status") != "complete" or not isinstance(files, dict):
        raise RunDirRefused(f"{rd.manifest_file}: status {manifest.get('status')!r} with "
                            f"{'no' if not isinstance(files, dict) else 'a'} file list; a verified run is complete "
                            "and lists its files (a run killed before its end, or of an older granlmp: run it again)")
    for name in sorted(set(files) | set(VERIFIED_FILES)):
        path = rd.path / name
        if name not in files or not path.is_file() or path.is_symlink():
            raise RunDirRefused(f"{path}: {'not listed in' if name not in files else 'missing, or not a regular file, though listed in'} "
                                "manifest.json; the run is not whole")
        if file_sha256(path) != files[name]:
            raise RunDirRefused(f"{path}: edited since the run wrote it (its sha256 is not the one manifest.json "
                                "lists); run it again, or restore the file")
    if rd.summary_status() != "complete":
        raise RunDirRefused(f"{rd.summary_file}: status {rd.summary_status()!r}; a verified run is complete")
    return manifest


def default_run_dir(scene: Scene, engine: str) -> Path:
    """runs/<name>-<engine>-<hash of the resolved scene>: reruns of one scene share it."""
    return Path("runs") / f"{scene.name}-{engine}-{scene_digest(scene)[:8]}"


def run(scene=None, *, engine: str | None = None, seed: int | None = None, out=None, overwrite: bool = False,
        resume: bool = False, ranks: int = 1, launcher: str | None = None, quiet: bool = True,
        overrides: dict | None = None, call: str | None = None, figure: bool = False) -> Run:
    """Run ``scene`` on ``engine`` into the run directory ``out``, and return it as a :class:`Run`.

    Parameters
    ----------
    scene : Scene, str or Path
        A scene, a scene file or a bundled scene's name (``"demo"``); None with ``resume``.
    engine : {'reference', 'lammps'}
        Default 'reference'; with ``resume``, the directory's (a different one is refused).
    seed : int, optional
        The run's seed instead of the scene's ``run.seed``.
    out : str or Path, optional
        The run directory (default ``runs/NAME-ENGINE-HASH``); required with ``resume``.
    overwrite : bool
        Replace the run ``out`` holds (granlmp's files only; other files are never removed).
    resume : bool
        Continue the interrupted run in ``out``.
    ranks : int
        MPI ranks of a LAMMPS run (the mpich wheel's mpiexec); ``launcher`` instead starts
        them with a site's command, e.g. ``"srun -n 64"``.
    quiet : bool
        No progress lines on stderr.
    overrides : dict, optional
        Scene keys to override, e.g. ``{"system.restitution": 0.95}``.
    figure : bool
        Also draw ``profiles.png`` (the profiles and the time series; 1-3 s of matplotlib), as
        ``granlmp run`` does unless ``--no-figure``.
    call : str, optional
        How the run was asked for, as the manifest records it (default: this process's command line).

    Raises
    ------
    granlmp.errors.InputError
        Bad input (exit status 2 on the command line); nothing is written.
    granlmp.errors.RunFailure
        The directory refused the run, or the run stopped (exit status 3).

    A run refused before it wrote anything leaves nothing behind; a run stopped by a
    signal (SIGINT, SIGTERM) keeps what it measured and returns with outcome 'interrupted'.
    """
    scene, engine, out = _target(scene, engine, seed, out, resume, ranks, launcher, overwrite, overrides)
    if call is None and scene is not None:
        call = (f"granlmp.run(scene {scene.name!r}, engine {engine!r}, out {str(out)!r}) in "
                + shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]))
    created = not out.exists()
    rd = RunDir(out).create()
    previous = _on_sigterm(_raise_interrupt)  # the lock is released on SIGTERM too
    try:
        with rd.lock(heartbeat=HEARTBEAT_SECONDS) as lock, _heartbeat(lock):
            if lock.note:
                print(f"granlmp run: note: {lock.note}", file=sys.stderr)
            if resume:
                target = _resume_target(rd, engine)
                if target is None:
                    return Run(out, "reused")
                scene, engine = target
                _check_ranks(engine, ranks, launcher)
            else:
                if rd.claim(scene, engine, overwrite=overwrite) == "complete":
                    return Run(out, "reused")
                _check_disk(scene, out)
                write_manifest(rd, scene, engine, call)
            try:
                summary = _run_engine(scene, engine, out, resume=resume, quiet=quiet, ranks=ranks, launcher=launcher)
            except BaseException as err:
                memory = _memory_failure(err, out)
                if isinstance(err, OSError) and not err.filename and err.errno is not None:
                    err.filename = str(out)  # a failed write names no file: name the run directory
                rd.remove_temporaries()
                if not resume and [e.name for e in rd.entries()] == [rd.manifest_file.name]:
                    rd.manifest_file.unlink()
                elif rd.manifest_file.exists():
                    with contextlib.suppress(Exception):  # the list of what it wrote, for --overwrite
                        finish_manifest(rd, None, resumed=resume)
                if memory is not None:
                    raise memory from None
                raise
            if figure:
                write_run_figure(out)
            finish_manifest(rd, "complete" if summary.get("status") == "complete" else "interrupted", resumed=resume)
    finally:
        _on_sigterm(previous)
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
    return Run(out, "complete" if summary.get("status") == "complete" else "interrupted")


# ----------------------------------------------------------------------------- the steps
def _target(scene, engine, seed, out, resume, ranks, launcher, overwrite, overrides):
    """(scene, engine, out), checked before anything is written; scene is None with ``resume``."""
    if engine is not None and engine not in ENGINES:
        raise SceneError("--engine", f"{engine!r}; allowed {', '.join(ENGINES)}")
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise SceneError("--np", f"{ranks!r}; allowed an integer >= 1")
    if resume:
        for given, option in ((out is None, "--out"), (scene is not None, "SCENE"), (overwrite, "--overwrite"),
                              (bool(overrides), "--set"), (seed is not None, "seed")):
            if given:
                raise SceneError(option, "--resume takes the run directory alone: granlmp run --resume --out DIR "
                                 "(its scene and engine are in DIR/manifest.json)" if option == "--out" else
                                 "not with --resume: the run directory holds the scene and the engine")
        out = Path(out)
        if not out.is_dir():
            raise PathError(f"{out}: {'is not a directory' if out.exists() else 'no such run directory'}")
        return None, engine, out
    if scene is None:
        raise SceneError("SCENE", "give a scene file (see inputs/scenes/), or --resume --out DIR")
    if not isinstance(scene, Scene):
        scene = load_scene(scene, overrides)
    elif overrides:
        scene = scene.with_overrides(overrides)
    if seed is not None:
        scene = scene.with_overrides({"run.seed": seed})
    engine = engine or "reference"
    _check_ranks(engine, ranks, launcher)
    if engine == "lammps":  # what heated_box.in does not model, refused before a file is written
        from granlmp.lammps.inputs import check_supported
        check_supported(scene)
    out = Path(out) if out is not None else default_run_dir(scene, engine)
    if out.exists() and not out.is_dir():
        raise PathError(f"{out}: exists and is not a directory; --out names a run directory")
    return scene, engine, out


def _check_ranks(engine: str, ranks: int, launcher) -> None:
    """``ranks`` and ``launcher`` against the engine and each other."""
    if launcher is not None:
        if engine != "lammps":
            raise SceneError("--launcher", "applies to --engine lammps only (the reference engine is serial; "
                             "run independent scenes in parallel instead: docs/cluster.md)")
        if ranks > 1:
            raise SceneError("--np", f"{ranks}, and --launcher {launcher!r}: the launcher sets the rank "
                             "count (its -n); give one of the two")
    if ranks > 1 and engine != "lammps":
        raise SceneError("--np", f"{ranks} ranks: --np applies to --engine lammps only (the reference "
                         "engine is serial; run independent scenes in parallel instead)")


def _memory_failure(err: BaseException, out: Path) -> RunFailure | None:
    """The one line of a run that failed for want of memory, or None: a MemoryError, ENOMEM, or an
    OSError of no system call (errno None: a library that could not be loaded, as llvmlite's under
    ``ulimit -v``, whose text the command line once printed as "[Errno None] None")."""
    if not (isinstance(err, MemoryError) or (isinstance(err, OSError) and err.errno in (None, errno.ENOMEM))):
        return None
    text = str(err.args[0] if isinstance(err, OSError) and err.errno is None and err.args else err).strip()
    what = (text.splitlines() or [type(err).__name__])[0].split(". ")[0][:200]  # its first sentence
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    if soft != resource.RLIM_INFINITY:
        return RunFailure(f"{out}: not enough memory under the address-space limit (ulimit -v) of "
                          f"{bytes_text(soft)}: {what}; raise the limit")
    if isinstance(err, OSError) and err.errno is None:
        return RunFailure(f"{out}: {what}")
    return RunFailure(f"{out}: not enough memory for this run ({what}); free memory or run a smaller scene")


def _check_disk(scene: Scene, out: Path) -> None:
    """Refuse a run whose time series and trajectory would not fit the free space of ``out``."""
    rows = scene.total_time / scene.run.sample_interval
    interval = scene.measure.trajectory_interval
    frames = scene.total_time / interval + 1 if interval > 0 else 0.0
    need = rows * DISK_BYTES_PER_ROW + frames * scene.system.n_particles * DISK_BYTES_PER_FRAME_DISK
    free = shutil.disk_usage(out).free
    if need > free:
        raise RunDirRefused(f"{out}: the run writes ~{bytes_text(need)} (time series, trajectory: "
                            f"measure.trajectory_interval = {interval:g}) and its file system has "
                            f"{bytes_text(free)} free")


def write_manifest(rd: RunDir, scene: Scene, engine: str, call: str | None = None) -> dict:
    """manifest.json, which run the directory holds and how it was made (:mod:`granlmp.provenance`),
    written when the run starts; the only place that writes it (:func:`finish_manifest` adds the end)."""
    check_output_path(rd.manifest_file)
    manifest = {"engine": engine, "scene_sha256": scene_digest(scene), "granlmp_version": __version__,
                "created": now_text(), **provenance(call), "started": now_text(), "started_epoch": time.time(),
                "ended": None, "pids": [os.getpid()]}
    write_json(rd.manifest_file, manifest)
    return manifest


def finish_manifest(rd: RunDir, status: str | None, resumed: bool = False) -> None:
    """The end of a run in its manifest: ``ended`` (time) and ``status`` (None: a run stopped by an
    error, which keeps its status), each resume's end, the pids of the processes that wrote it
    (``pids``: their ``.NAME.PID.tmp``) and ``files``: name -> SHA-256 of every file the run wrote
    (a regular file of granlmp's names), which ``--overwrite`` removes and :func:`verify_run` checks."""
    manifest = rd.read_manifest()
    if manifest is None:
        return
    before = dict(manifest)
    if status is not None:
        manifest.update(ended=now_text(), status=status)
    if status is not None:  # (a run stopped by an error removed its temporaries itself)
        manifest["pids"] = sorted({*manifest.get("pids", []), os.getpid()})
        if resumed:
            manifest["resumes"] = [*manifest.get("resumes", []), now_text()]
    manifest["files"] = {e.name: file_sha256(e.path) for e in rd.entries()
                         if e.is_file(follow_symlinks=False) and e.name != MANIFEST_NAME
                         and not fnmatch(e.name, ".*.tmp") and any(fnmatch(e.name, p) for p in OWN_FILES)}
    if status is not None or manifest != before:  # a run refused before it wrote anything leaves it as it was
        write_json(rd.manifest_file, manifest)


def _resume_target(rd: RunDir, engine: str | None):
    """(scene, engine) of the run to continue in ``rd``, from its manifest; None when complete."""
    manifest = rd.read_manifest()
    if manifest is None:
        raise RunDirRefused(f"{rd.path}: no manifest.json, so not a run started by granlmp run: nothing to "
                            "resume (start it again: granlmp run SCENE --out DIR --overwrite)")
    if manifest["engine"] not in ENGINES:
        raise RunDirRefused(f"{rd.manifest_file}: engine {manifest['engine']!r} is none of {', '.join(ENGINES)}")
    if engine is not None and engine != manifest["engine"]:
        raise SceneError("--engine", f"{engine!r}, but {rd.path} holds a {manifest['engine']!r} run "
                         "(manifest.json); give no --engine with --resume")
    links = [e.name for e in rd.entries() if e.is_symlink()]
    if links:
        raise RunDirRefused(f"{rd.path / links[0]}: is a symbolic link; a run writes its files only as regular "
                            "files of its own directory, never through a link: cannot resume")
    scene = rd.read_scene()
    if scene_digest(scene) != manifest["scene_sha256"]:
        raise RunDirRefused(f"{rd.scene_file}: changed since the run started (its sha256 is not the one of "
                            "manifest.json); cannot resume")
    return None if rd.summary_status() == "complete" else (scene, manifest["engine"])


def _run_engine(scene, engine: str, out: Path, *, resume: bool, quiet: bool, ranks: int, launcher) -> dict:
    """The engine's run into ``out``; returns its summary."""
    if engine == "reference":
        from granlmp import reference  # each engine is loaded only by the runs that use it

        return reference.run_scene(scene, out, resume=resume, quiet=quiet)
    from granlmp import lammps

    return lammps.run_scene(scene, out, resume=resume, quiet=quiet, n_procs=ranks, launcher=launcher)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _on_sigterm(handler):
    """Install ``handler`` for SIGTERM and return the previous one (None off the main thread)."""
    if handler is None:
        return None
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


@contextlib.contextmanager
def _heartbeat(lock):
    """While the block runs, a thread refreshes ``lock``'s heartbeat every ``lock.heartbeat``
    seconds (a lock of another host whose heartbeat stopped is stale), and, for a run whose
    starter asked for it (``GRANLMP_STOP_WITH_PARENT`` = the starter's pid), stops the run as
    SIGTERM does (interrupted, resumable) within a second of the starter's end."""
    parent = os.environ.get(STOP_WITH_PARENT)
    stop = threading.Event()

    def beat():
        last, watching = 0.0, parent is not None
        while not stop.wait(1.0):
            if watching and str(os.getppid()) != parent:
                watching = False
                os.kill(os.getpid(), signal.SIGTERM)
                with contextlib.suppress(OSError):  # stderr was the starter's: maybe a broken pipe
                    print(f"granlmp run: note: the process that started this run (pid {parent}) is gone; "
                          "stopping (resume it with --resume)", file=sys.stderr)
            last += 1.0
            if last >= lock.heartbeat:
                last = 0.0
                with contextlib.suppress(OSError):  # a file system hiccup: the next beat may pass
                    lock.beat()

    thread = threading.Thread(target=beat, name="run.lock heartbeat", daemon=True)
    thread.start()
    try:
        yield lock
    finally:
        stop.set()
        thread.join()



#: The figure of one run, in its run directory (:func:`write_run_figure`)
RUN_FIGURE = "profiles.png"


def write_run_figure(run_dir) -> Path | None:
    """``RUN_DIR/profiles.png``: the run's profiles and time series (:func:`granlmp.analysis.plots.run_figure`),
    from its profiles.csv, timeseries.csv and scene.toml; returns the path, or None for a run
    stopped before its first sample (no profiles.csv, or no row of timeseries.csv yet)."""
    from granlmp.analysis.plots import run_figure, save_figure  # only a run that draws pays for matplotlib

    rd = RunDir(run_dir)
    if not rd.profiles_file.is_file() or not rd.timeseries_file.is_file():
        return None
    scene = rd.read_scene()
    ts = read_csv_columns(rd.timeseries_file)
    if not len(ts["time"]):
        return None
    end = min(scene.total_time, max(float(t) for t in ts["time"] if t == t))
    fig = run_figure(read_csv_columns(rd.profiles_file), ts, equilibration_time=scene.run.equilibration_time,
                     end_time=end, title=f"{scene.name}: N = {scene.system.n_particles}, {scene.system.length:g} x "
                                         f"{scene.system.width:g} d, r = {scene.system.restitution:g}")
    return save_figure(fig, rd.path / RUN_FIGURE)


def analyse(source, *, scene=None, out, call: str | None = None) -> Run:
    """``granlmp analyse``: a trajectory dump of either engine (or a run directory holding one)
    analysed into the run directory ``out``, under its lock, with its manifest (engine
    ``<engine>-analysed``), so that ``granlmp report`` and ``granlmp fit`` take it as a run."""
    from granlmp.lammps import analyse as dump_analysis  # loaded only by the calls that analyse

    src = dump_analysis.dump_and_scene(source, scene)
    out = dump_analysis.check_out(out, src)
    resolved = load_scene(src.scene_file)
    created = not out.exists()
    rd = RunDir(out).create()
    try:
        with rd.lock():
            dump_analysis.analyse_dump(src.dump, src.scene_file, out, run_dir=src.run_dir)
            write_manifest(rd, resolved, rd.read_summary()["engine"], call)
            finish_manifest(rd, "complete")
    finally:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a refused dump leaves nothing behind
    return Run(out, "complete")
