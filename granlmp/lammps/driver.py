"""The LAMMPS run driver: one run directory written from a LAMMPS instance, interval by interval.

:func:`drive` runs :class:`_Run` on every rank (all ranks under mpiexec drive the same
LAMMPS instance through ``inputs/lammps/heated_box.in``).  After each sample interval
rank 0 extracts the frame in-process into the engine-agnostic
:class:`granlmp.analysis.measure.sampler.SceneSampler`, takes the interval's wall tallies and flights and
writes a timeseries row; at the end it writes the profiles, histograms and summary.json.

What is measured follows the scene, and is tallied inside LAMMPS by the plugin
(:mod:`granlmp.lammps.plugin`) without any event dump: the walls by ``fix wall/tally`` and,
with ``measure.mean_free_path``, the collisions and free flights by ``fix flight/tally``
(binned sums per interval).  When the plugin cannot be built (a one-line notice says so)
they are read from the interval's event dumps instead (:mod:`granlmp.lammps.events`: the
walls dump, and the contacts dump for the flights, :class:`FlightTracker`).

Times are counted from t = 0 on the grid t = k sample_interval, k = 1, 2, ... (the
equilibration time is a whole number of intervals, :func:`~granlmp.lammps.contact.time_step`);
the sampling window is the intervals that end after the equilibration time.

LAMMPS runs with the run directory as its working directory and sees only the fixed
relative names of :mod:`granlmp.lammps.inputs`, so no part of the user's path is ever
parsed as LAMMPS input (spaces, quotes, ``$`` and non-ASCII names are all safe).

SIGINT, SIGTERM, the file ``.stop`` in the run directory (the MPI launcher's way to
reach every rank) or the end of the launching process
(:func:`granlmp.lammps.lifeline.launcher_alive`) stop the run at the end of the current
interval; a stop on any rank stops all.  ``lammps.restart`` and ``checkpoint.npz`` are
written every sampling_time / blocks and at the end, for ``resume``: the checkpoint is
plain data (:mod:`granlmp.checkpoint`, never a pickle) holding the sampler's and the
flight tracker's states, the tallies and the SHA-256 of the restart file, which is
checked before LAMMPS reads it (:mod:`granlmp.lammps.runstate`).  The
heated wall's random stream is re-seeded at every interval (heated_box.in,
``${heat_fix}``), so a resumed run is the uninterrupted one bit for bit
(docs/lammps_engine.md, "Checkpoints and resume").
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np

from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.analysis.stats.steady import steady_state_fields
from granlmp.checkpoint import scene_digest, write_checkpoint
from granlmp.lammps.contact import MAX_OVERLAP, RunError, time_step
from granlmp.lammps.events import (FlightTracker, WallTally, flight_tally, read_events, read_stress, read_virial,
                                   scale_to_total, wall_tally)
from granlmp.lammps.inputs import (DATA_NAME, INPUT_FILE, LOG_NAME, PREFIX, RESTART_NAME, TRAJECTORY_NAME,
                                   bare_command, command_line, input_variables, trajectory_dump_every)
from granlmp.lammps.lifeline import LAUNCHER_ENV, launcher_alive
from granlmp.lammps.loader import LammpsUnavailable, load_lammps
from granlmp.lammps.plugin import PluginUnavailable, fallback_notice, lammps_version, register, wall_tally_library
from granlmp.lammps.runstate import (CHECKPOINT_VERSION, ENGINE_NAME, RESTART_TMP, RunState, file_sha256,
                                     load_checkpoint, verified_restart)
from granlmp.rundir import RunDir, TimeseriesWriter
from granlmp.scene import Scene

#: A file of this name in the run directory asks every rank to stop.
STOP_NAME = ".stop"
#: Wall seconds between progress lines.
PROGRESS_SECONDS = 2.0


@contextlib.contextmanager
def working_directory(path: Path):
    """Run the block with ``path`` as the process's working directory (restored after).

    The serial engine drives LAMMPS in this process, so this holds for the run's duration:
    a serial run is not to share its process with other threads that use relative paths.
    """
    before = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(before)


class _Progress:
    def __init__(self, total_time: float, quiet: bool, start_time: float):
        self.total, self.quiet, self.t0 = total_time, quiet, start_time
        self.wall0 = time.monotonic()
        self.last = 0.0

    def update(self, t: float, force: bool = False) -> None:
        if self.quiet:
            return
        now = time.monotonic()
        if not force and now - self.last < PROGRESS_SECONDS:
            return
        self.last = now
        elapsed = now - self.wall0
        rate = (t - self.t0) / elapsed if elapsed > 0 else float("nan")
        left = (self.total - t) / rate if rate > 0 else float("nan")
        print(f"lammps: t = {t:.1f} / {self.total:.1f}  {rate:.2f} time units/s  ~{left:.0f} s left",
              file=sys.stderr, flush=True)


def run_interval(lmp, steps: int, reopen: bool, dumps: tuple[str, ...] = ("walls", "contacts")) -> None:
    """One sample interval of the input's run with one set of event files.

    First the heated wall is re-created with the interval's seed (``${heat_fix}``) and,
    with the walls dump, the forces the interval starts with are stored for the wall
    events (``${event_forces}``), both as a run continued from a restart file at this
    step does them.  ``dumps``: the event dumps the input writes (``walls`` unless
    ``-var walls plugin``, ``contacts`` with ``-var flights 1``); ``reopen``: open them
    anew (heated_box.in opens them for the first interval).  The dumps are closed at the
    end, so that the files are complete when read (they are not flushed every step).
    """
    lmp.command("${heat_fix}")
    if dumps:
        lmp.command("${event_forces}")
    if reopen:
        for name in dumps:
            lmp.command(f"${{open_{name}}}")
            lmp.command(f"${{modify_{name}}}")
    lmp.command(f"run {steps} post no")
    for name in dumps:
        lmp.command(f"undump {name}")


# ----------------------------------------------------------------------------- the run
class _Run:
    """One LAMMPS run directory being written (fresh or resumed), on one rank.

    Every rank makes the same LAMMPS calls in the same order (gathers and reductions
    are collective); only rank 0 reads the event files and writes the outputs.
    """

    def __init__(self, scene: Scene, out_dir: Path, *, resume: bool, quiet: bool):
        self.lammps = _load()
        self.scene, self.out, self.resume, self.quiet = scene, Path(out_dir), resume, quiet
        self.rd = RunDir(self.out)
        self.ts = time_step(scene)
        self.scene_sha256 = scene_digest(scene)
        self.state: RunState | None = None
        restart_in = RESTART_NAME
        if resume:
            self.state, sha256 = load_checkpoint(self.out, scene)
            restart_in = verified_restart(self.out, sha256).name
        self.flights = scene.measure.mean_free_path  # contacts are tracked only for the mean free path
        library, notice = self.plugin_library()
        self.plugin = library is not None  # walls by fix wall/tally, flights by fix flight/tally
        self.dumps = () if self.plugin else ("walls", "contacts") if self.flights else ("walls",)
        # LAMMPS runs in the run directory (drive) and is given fixed relative names only
        log = f"lammps.resume{int(time.time())}.log" if resume else LOG_NAME
        self.variables = input_variables(scene, PREFIX, start="restart" if resume else "data", data=DATA_NAME,
                                         restart_in=restart_in, dump_every=trajectory_dump_every(scene),
                                         events=1, resume=resume, walls="plugin" if self.plugin else "dump",
                                         pxx="cartesian" if library is None else "plugin")
        try:
            self.lmp = self.lammps.lammps(cmdargs=["-screen", "none", "-nocite", "-log", log]
                                          + command_line(self.variables))
            if library is not None:
                register(self.lmp, library)
        except PluginUnavailable as err:
            raise RunError(f"the wall-tally plugin could not be loaded: {err}") from None
        except Exception as err:  # LAMMPS raises plain Exceptions
            raise RunError(f"LAMMPS could not start: {err}") from None
        self.rank = self.lmp.extract_setting("world_rank")
        if self.rank == 0 and notice:  # also when quiet: the run is slower than it could be
            print(notice, file=sys.stderr, flush=True)
        if self.rank == 0 and not resume:  # the same physics as a bare lmp command, for users who run LAMMPS
            (self.out / "lammps_command.txt").write_text(bare_command(self.variables, self.out) + "\n")
        self.n = scene.system.n_particles
        self.walls_file = self.out / f"{PREFIX}.walls.events"
        self.contacts_file = self.out / f"{PREFIX}.contacts.events"
        self.stress_file, self.virial_file = self.out / f"{PREFIX}.stress", self.out / f"{PREFIX}.virial"
        self.stress_offset = self.virial_offset = 0  # the input (re)creates the files, also on resume
        self.bin_area = (scene.system.length / scene.measure.bins) * scene.system.width
        self.signals: list = []
        self.launcher = os.environ.get(LAUNCHER_ENV)
        self.writer: TimeseriesWriter | None = None
        self.progress: _Progress | None = None

    def plugin_library(self) -> tuple[Path | None, str]:
        """(the plugin library to use, or None; the notice when it cannot be built).

        Its fix wall/tally tallies the walls, its fix flight/tally the collisions and flights
        (with the mean free path), its compute stress/xline gives P_xx(x).  Every rank builds or finds the
        same cached library (the build is atomic, so concurrent ranks are safe).
        """
        try:
            return wall_tally_library(lammps_version()), ""
        except PluginUnavailable as err:
            return None, fallback_notice(str(err))

    # ----- checkpoint ----------------------------------------------------------
    def checkpoint(self) -> None:
        """The restart file (every rank takes part) and checkpoint.npz (rank 0).

        The restart file is written as lammps.restart.tmp, its SHA-256 goes into
        checkpoint.npz (written atomically), and only then is it renamed to lammps.restart:
        at any moment the checkpoint's restart file is one of the two
        (:func:`verified_restart`).
        """
        self.lmp.command(f"write_restart {RESTART_TMP}")
        if self.plugin and self.flights:  # fix flight/tally's flight starts, by id (collective)
            self.state.flights.load_starts(self.flight_starts())
        if self.rank == 0:
            tmp = self.out / RESTART_TMP
            trajectory = self.out / TRAJECTORY_NAME
            self.state.trajectory_bytes = trajectory.stat().st_size if trajectory.exists() else 0
            write_checkpoint(self.rd.checkpoint_file, self.state.plain(file_sha256(tmp)), engine=ENGINE_NAME,
                             version=CHECKPOINT_VERSION, scene_sha256=self.scene_sha256)
            os.replace(tmp, self.out / RESTART_NAME)

    # ----- set-up --------------------------------------------------------------
    def setup(self) -> None:
        """Read the input, add the stop reduction and thermo output; the state, timeseries and progress."""
        lmp = self.lmp
        try:
            lmp.file(str(INPUT_FILE))
            lmp.command("variable stopflag equal 0")
            lmp.command("variable stopme atom v_stopflag")
            lmp.command("compute stopred all reduce max v_stopme")
            lmp.command("thermo_style custom step time atoms v_kinetic v_overlap c_stopred")
            lmp.command(f"thermo {self.ts.steps_per_sample}")
            lmp.command("thermo_modify norm no lost error")
        except Exception as err:
            raise RunError(f"LAMMPS rejected the input: {_lammps_message(err)}") from None
        if self.state is None:
            ke0 = _kinetic_energy(_gather(lmp, "v", self.n))
            self.state = RunState(sampler=SceneSampler.for_scene(self.scene) if self.rank == 0 else None,
                                flights=FlightTracker(self.n), time=0.0, ke0=ke0,
                                ke_window_start=ke0 if self.scene.run.equilibration_time == 0 else float("nan"))
        state = self.state
        if self.plugin and self.flights and self.resume:  # the flights under way, into fix flight/tally
            self.set_flight_starts(state.flights.starts())
        if self.rank == 0:
            self.writer = TimeseriesWriter(self.rd.timeseries_file, resume_after=state.time if self.resume else None,
                                           expected_times=self.written_times(state.time) if self.resume else None)
            if not self.resume:
                self.writer.write(0.0, state.ke0 / self.n, state.ke0, 0 if self.flights else float("nan"), 0.0, 0.0)
        self.progress = _Progress(self.scene.total_time, self.quiet or self.rank != 0, state.time)

    def written_times(self, t: float) -> list[float]:
        """The times of the rows timeseries.csv holds once the run has reached ``t``: 0 and every
        sample interval up to ``t`` (:meth:`run` writes k * sample_interval), checked on resume."""
        interval = self.scene.run.sample_interval
        return [k * interval for k in range(int(round(t / interval)) + 1)]

    # ----- main loop -------------------------------------------------------------
    def run(self) -> str:
        """Advance to the end or to a stop; return 'complete' or 'interrupted'."""
        self.setup()
        run = self.scene.run
        checkpoint_every = max(1, int(round(run.sampling_time / run.blocks / run.sample_interval)))
        k = int(round(self.state.time / run.sample_interval))
        k_end = int(round(self.scene.total_time / run.sample_interval))
        status = "interrupted"
        first = True
        wall_start = time.monotonic()
        while k < k_end:
            self.advance(reopen=not first)
            first = False
            k += 1
            if self.at_stop(k * run.sample_interval):
                break
            if k % checkpoint_every == 0 and k < k_end:  # the last one follows the loop
                self.checkpoint()
        else:
            status = "complete"
        self.state.wall_time += time.monotonic() - wall_start
        self.checkpoint()
        return status

    def advance(self, reopen: bool) -> None:
        """One sample interval; this rank's stop request goes to all through the reduction stopred."""
        stop = int(bool(self.signals) or (self.out / STOP_NAME).exists() or not launcher_alive(self.launcher))
        self.lmp.command(f"variable stopflag equal {stop}")
        loop0 = time.perf_counter()
        try:
            run_interval(self.lmp, self.ts.steps_per_sample, reopen=reopen, dumps=self.dumps)
        except Exception as err:
            self.state.atoms_lost = max(self.state.atoms_lost, _atoms_lost(err))
            raise RunError(_classify(err)) from None
        self.state.loop_time += time.perf_counter() - loop0
        self.state.atom_steps += float(self.ts.steps_per_sample) * self.n
        self.lmp.command("set group all z 0.0")

    def at_stop(self, t: float) -> bool:
        """The checks and measurements at the end of the interval ending at ``t`` [time]; True: stop."""
        lmp, state, n = self.lmp, self.state, self.n
        state.time = t
        natoms = int(lmp.get_natoms())
        if natoms != n:
            state.atoms_lost = n - natoms
            raise RunError(f"{n - natoms} atoms lost at t = {t:g}; lower the time step "
                           "(raise lammps.steps_per_contact) or raise lammps.stiffness")
        overlap = max(0.0, float(lmp.extract_variable("overlap")))
        state.max_overlap = max(state.max_overlap, overlap)
        pos = _gather(lmp, "x", n)
        vel = _gather(lmp, "v", n)
        stop_all = float(lmp.extract_compute("stopred", self.lammps.LMP_STYLE_GLOBAL,
                                             self.lammps.LMP_TYPE_SCALAR)) > 0.5
        tally = self.plugin_tally() if self.plugin else None  # collective: every rank reads them
        flights = self.plugin_flights() if self.plugin and self.flights else None
        if self.rank == 0:
            self.record(t, pos, vel, tally, flights)
        if overlap > MAX_OVERLAP:
            raise RunError(f"overlap {overlap:.3g} d at t = {t:g} exceeds {MAX_OVERLAP:g} d; "
                           "raise lammps.stiffness")
        return stop_all

    def plugin_tally(self) -> WallTally:
        """The interval's wall tallies from fix wall/tally (summed over the interval's run and the ranks)."""
        def value(k: int) -> float:
            return float(self.lmp.extract_fix("wtally", self.lammps.LMP_STYLE_GLOBAL,
                                              self.lammps.LMP_TYPE_VECTOR, k))
        sums = [value(k) for k in range(5)]
        return WallTally(energy_injected=sums[0], heated_hits=int(round(sums[1])), impulse_far=sums[2],
                         impulse_side=sums[4], impulse_far_mid=sums[3])

    def plugin_flights(self) -> tuple[float, np.ndarray]:
        """The interval's (collisions, flight sums (3, bins)) from fix flight/tally (:func:`flight_tally`)."""
        values = [float(self.lmp.extract_fix("ftally", self.lammps.LMP_STYLE_GLOBAL, self.lammps.LMP_TYPE_VECTOR, k))
                  for k in range(1 + 3 * self.scene.measure.bins)]
        return flight_tally(np.array(values), self.scene.measure.bins)

    def flight_starts(self) -> np.ndarray:
        """fix flight/tally's per-atom (x, y, started) of every disk, by id, shape (n, 3) (collective)."""
        return np.ctypeslib.as_array(self.lmp.gather("f_ftally", 1, 3)).reshape(self.n, 3).copy()

    def set_flight_starts(self, starts: np.ndarray) -> None:
        """Give fix flight/tally the per-atom (x, y, started) of every disk, by id (collective)."""
        data = np.ascontiguousarray(starts, dtype=float).reshape(-1)
        self.lmp.scatter("f_ftally", 1, 3, np.ctypeslib.as_ctypes(data))

    # ----- rank 0: tallies, samples, the timeseries ------------------------------
    def record(self, t: float, pos: np.ndarray, vel: np.ndarray, tally: WallTally | None,
               binned: tuple[float, np.ndarray] | None = None) -> None:
        """The interval's wall and flight tallies, its sample when in the window, its timeseries row.

        ``tally``: the plugin's; None: from the walls event dump.  ``binned``: the plugin's
        (collisions, flight sums); None: from the event dumps (when the flights are tracked).
        """
        state, t_eq = self.state, self.scene.run.equilibration_time
        wsteps, wrows = np.zeros(0, dtype=np.int64), np.zeros((0, 11))
        if tally is None:
            wsteps, wrows = read_events(self.walls_file, 11)
            tally = wall_tally(wrows, 0.5 * self.ts.dt, self.scene.system.length, self.scene.system.width)
        collisions, flights = binned if binned is not None else self.read_flights(wsteps, wrows)
        state.collisions += collisions
        state.injected += tally.energy_injected
        state.hits += tally.heated_hits
        ke = _kinetic_energy(vel)
        if abs(t - t_eq) < 1e-9 * max(1.0, t_eq):
            state.ke_window_start = ke
        if t > t_eq + 1e-9:
            self.add_to_window(collisions, tally)
            self.sample(t, pos, vel, tally, flights)
        self.writer.write(t, ke / self.n, ke, state.collisions, state.injected, state.injected - (ke - state.ke0))
        self.progress.update(t)

    def read_flights(self, wsteps: np.ndarray, wrows: np.ndarray):
        """(collisions, (start_x, length) of the flights completed) of the interval, from the event dumps
        (the fallback without the plugin); (NaN, None) untracked."""
        if not self.flights:  # the counts stay NaN (null in summary.json, empty in timeseries.csv)
            return float("nan"), None
        csteps, crows = read_events(self.contacts_file, 3)
        flights = self.state.flights.update(
            np.concatenate([wsteps, csteps]), np.concatenate([wrows[:, 0], crows[:, 0]]),
            np.concatenate([wrows[:, 1:3], crows[:, 1:3]]))
        return 0.5 * len(crows), flights

    def add_to_window(self, collisions: float, tally: WallTally) -> None:
        w = self.state.window
        w["collisions"] += collisions
        w["injected"] += tally.energy_injected
        w["hits"] += tally.heated_hits

    def sample(self, t: float, pos: np.ndarray, vel: np.ndarray, tally: WallTally, flights) -> None:
        """The sample at ``t``: frame, wall momenta, the interval's flights and collisional stress."""
        sampler, interval = self.state.sampler, self.scene.run.sample_interval
        length, width = self.scene.system.length, self.scene.system.width
        sampler.sample(Frame(time=t, length=length, width=width, positions=pos[:, :2].copy(),
                             velocities=vel[:, :2].copy()))
        sampler.add_wall_momentum(t, interval, [tally.impulse_far, tally.impulse_far_mid, tally.impulse_side])
        # flights that ended in this interval, in the block of its middle: binned by fix
        # flight/tally (count, length sum, square sum per bin), or (start x, length) each
        if isinstance(flights, np.ndarray):
            sampler.add_binned(t - 0.5 * interval, None, flights=flights[:2])
        elif flights is not None:
            sampler.add_flights(*flights, t - 0.5 * interval)
        # the interval's collisional transfer: P_xx,coll x bin area x interval
        pxx, self.stress_offset = read_stress(self.stress_file, self.scene.measure.bins, self.stress_offset)
        total, self.virial_offset = read_virial(self.virial_file, self.virial_offset)
        sampler.add_collisional_stress_bins(scale_to_total(pxx, self.bin_area, total) * self.bin_area * interval,
                                            t - 0.5 * interval)

    # ----- outputs ---------------------------------------------------------------
    def close_timeseries(self) -> None:
        if self.writer is not None:
            self.writer.close()

    def finish(self, status: str) -> dict | None:
        """Rank 0 writes the results (when there is a state to write); every rank closes LAMMPS."""
        try:
            version = self.lmp.version()
        except Exception:
            version = None
        summary = None
        if self.rank == 0 and self.state is not None and self.state.sampler is not None:
            summary = self.write_results(status, version)
        try:
            self.lmp.close()
        except Exception:
            pass
        return summary

    def summary(self, status: str, version) -> dict:
        """summary.json's values (without the steady-state verdict) from what was measured."""
        state, scene, ts, w = self.state, self.scene, self.ts, self.state.window
        sampling_done = max(0.0, state.time - scene.run.equilibration_time)
        ke_now = float(self.rd.read_timeseries()["kinetic_energy"][-1])
        dissipated = (w["injected"] - (ke_now - state.ke_window_start)) if sampling_done > 0 else 0.0
        summary = {
            "engine": "lammps", "engine_version": version, "seed": scene.run.seed, "status": status,
            "wall_time_s": state.wall_time, "simulated_time": state.time, "sampling_time": sampling_done,
            "n_particles": scene.system.n_particles, "collisions_sampled": _count_or_none(w["collisions"]),
            "wall_hits_sampled": int(round(w["hits"])), "energy_injected": w["injected"],
            "energy_dissipated": dissipated,
            "steps": int(round(state.time / ts.dt)), "timestep": ts.dt, "contact_time": ts.contact_time,
            "trajectory_time_unit": ts.dt,  # a frame of trajectory.lammpstrj is at TIMESTEP * this, as the exact engine's
            "steps_per_sample": ts.steps_per_sample,
            "atom_steps_per_second": state.atom_steps / state.loop_time if state.loop_time > 0 else None,
            "max_overlap": state.max_overlap, "atoms_lost": state.atoms_lost,
        }
        summary.update(state.sampler.scalars())
        summary.update(state.sampler.wall_pressures())
        return summary

    def write_results(self, status: str, version) -> dict:
        """profiles.csv, velocity_hist.npz and summary.json (last); returns the summary."""
        sampler = self.state.sampler
        if sampler.profiles.acc.n_blocks:
            self.rd.write_profiles(sampler.profile_columns())
            hist = sampler.histogram_arrays()
            if hist is not None:
                self.rd.write_histograms(hist)
        summary = self.summary(status, version)
        self.rd.write_summary(summary, steady_state_fields(self.rd.read_timeseries(),
                                                           self.scene.run.equilibration_time,
                                                           self.scene.run.blocks))
        return summary


def drive(scene: Scene, out_dir: Path, resume: bool, quiet: bool) -> dict | None:
    """Run ``scene`` into ``out_dir`` on this rank; rank 0 returns the summary, other ranks None.

    Raises
    ------
    RunError
        after the partial outputs are written (status ``interrupted``), or before anything
        is written when the checkpoint or the restart file cannot be used.
    """
    out = Path(os.path.abspath(out_dir))
    with working_directory(out):
        return _drive(scene, out, resume, quiet)


def _drive(scene: Scene, out: Path, resume: bool, quiet: bool) -> dict | None:
    run = _Run(scene, out, resume=resume, quiet=quiet)
    handlers = {}
    for sig in (signal.SIGINT, signal.SIGTERM):  # every rank: mpiexec forwards signals to all
        with contextlib.suppress(ValueError):  # off the main thread (a Dask worker's task): no handler
            handlers[sig] = signal.signal(sig, lambda s, f: run.signals.append(s))
    status, error = "interrupted", None
    try:
        status = run.run()
    except RunError as err:
        error = err
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)
        run.close_timeseries()
    summary = run.finish(status)
    if error is not None:
        raise error
    return summary


# ----------------------------------------------------------------------------- helpers of the run
def _gather(lmp, name: str, n: int) -> np.ndarray:
    data = lmp.gather_atoms(name, 1, 3)
    return np.ctypeslib.as_array(data).reshape(n, 3).astype(float)


def _kinetic_energy(vel: np.ndarray) -> float:
    return 0.5 * float((vel[:, :2] ** 2).sum())


def _count_or_none(value: float):
    """A tallied count as an int; None (JSON null) when it was not tracked (NaN)."""
    return int(round(value)) if math.isfinite(value) else None


def _lammps_message(err: Exception) -> str:
    text = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    for ln in text:
        if "ERROR" in ln:
            return ln
    return text[0] if text else type(err).__name__


def _atoms_lost(err: Exception) -> int:
    """Atoms LAMMPS reports lost in its error ("Lost atoms: original N current M"), else 0."""
    lost = re.search(r"original (\d+) current (\d+)", str(err))
    return int(lost.group(1)) - int(lost.group(2)) if lost else 0


def _classify(err: Exception) -> str:
    msg = _lammps_message(err)
    if "Lost atoms" in msg:
        return (f"LAMMPS lost atoms ({msg}); lower the time step (raise lammps.steps_per_contact) "
                "or raise lammps.stiffness")
    return f"LAMMPS error: {msg}; check the lammps table of the scene"


def _load():
    try:
        return load_lammps()
    except LammpsUnavailable as err:
        raise RunError(str(err)) from None
