"""The run driver: a scene in, a run directory out (README.md, "Run directory").

:func:`run_scene` advances a :class:`~reference_sim.simulation.Simulation`, made from
the scene's plain parameters (:func:`granlmp.reference.params.params_from_scene`), from
stop to stop.  Stops are the union of the time-series grid (every
``sample_interval`` from t = 0), the sample grid (``equilibration_time + k
sample_interval``, k = 1..n_samples), the trajectory grid, the start of the
sampling window and the end.  The stops run in compiled code
(:mod:`reference_sim.sampling`: time-series rows and samples binned into block
sums); the driver takes over in chunks of events, so that a signal, the
progress line and the periodic checkpoint are served within a fraction of a
second, and at the stops that need it (the start of the sampling window, a
trajectory frame).  The chunking never changes the trajectory.

Counters are cumulative since t = 0; the summary's window quantities are the
differences from their values at the start of the sampling window.
"""

from __future__ import annotations

import contextlib
import gc
import io
import math
import os
import signal
import sys
import time as _time
from pathlib import Path

import numba
import numpy as np

from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.stats.block_sums import NotComputedError
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.analysis.measure.state import StateError, read_fields, read_state
from granlmp.analysis.stats.steady import steady_state_fields
from granlmp.errors import RunError
from granlmp.checkpoint import (CheckpointError, checkpoint_bound, read_checkpoint, scene_digest,
                                write_checkpoint)
from granlmp.placement import initial_state
from granlmp.reference.params import params_from_scene
from granlmp.rundir import RunDir, TimeseriesWriter, check_output_path
from granlmp.scene import Scene
import reference_sim
from reference_sim import core, sampling
from reference_sim.sampling import StopLoop
from reference_sim.simulation import JIT_ENABLED, Simulation
from reference_sim.snapshot import SnapshotError

ENGINE_NAME = "reference"
ENGINE_VERSION = reference_sim.__version__
#: Version of the checkpoint's state (:meth:`_Run.checkpoint_state`); 1 was a pickle, 2 had
#: no block sums of the stop loop, 3 stored the event calendar's tournament tree.
CHECKPOINT_VERSION = 4
#: LAMMPS dumps need integer steps: a frame at time t is written as step round(t / DUMP_TIME_UNIT).
DUMP_TIME_UNIT = 1.0e-3
#: Wall seconds between progress lines and between periodic checkpoints.
PROGRESS_SECONDS = 2.0
CHECKPOINT_SECONDS = 300.0
#: A checkpoint is also written when the simulated time has advanced by one block of the
#: sampling window (``sampling_time / blocks``) since the last one, but never sooner than this
#: many wall seconds after it: a crash loses at most min(CHECKPOINT_SECONDS, max(one block,
#: CHECKPOINT_MIN_SECONDS)) of work, plus one kernel call.
CHECKPOINT_MIN_SECONDS = 2.0
#: Wall seconds one kernel call should take (the chunk adapts to the event rate).
CHUNK_SECONDS = 0.2
#: the walls' cumulative momentum counters, in the order of the sampler's WallObservable
WALL_MOMENTA = ("momentum_far_wall", "momentum_far_wall_mid", "momentum_side_walls")


# ----- stops -------------------------------------------------------------------
def stop_schedule(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Times [time] at which the driver stops the kernel, and what to do there.

    Returns
    -------
    times : ndarray, shape (S,), increasing
    flags : ndarray of int, shape (S,): bit 1 time-series row, 2 sample, 4 trajectory frame,
        8 start of the sampling window, 16 end.
    """
    run = scene.run
    total = scene.total_time
    dt = run.sample_interval
    parts = [(np.arange(int(math.floor(total / dt + 1e-9)) + 1) * dt, 1),
             (np.array([scene.sample_time(k) for k in range(1, scene.n_samples + 1)]), 2)]
    if scene.measure.trajectory_interval > 0:
        ti = scene.measure.trajectory_interval
        parts.append((np.arange(int(math.floor(total / ti + 1e-9)) + 1) * ti, 4))
    parts += [(np.array([run.equilibration_time]), 8), (np.array([total]), 16)]
    times = np.concatenate([t for t, _ in parts])
    flags = np.concatenate([np.full(len(t), f, dtype=np.int64) for t, f in parts])
    # times equal to 1e-9 are one stop, at the time of its first entry, with every flag
    keys, first, which = np.unique(np.round(times * 1e9), return_index=True, return_inverse=True)
    merged = np.zeros(len(keys), dtype=np.int64)
    np.bitwise_or.at(merged, which.reshape(-1), flags)
    return times[first], merged


class _Timeseries(TimeseriesWriter):
    """timeseries.csv, taking many rows at once: the text of :meth:`TimeseriesWriter.write`, one
    flush per call."""

    def write_rows(self, rows: np.ndarray) -> None:
        """Rows of (time, temperature, kinetic energy, collisions, injected, dissipated), shape (k, 6)."""
        if len(rows):
            self._fh.write("".join(f"{t!r},{temp!r},{ke!r},{int(c)},{inj!r},{dis!r}\n"
                                   for t, temp, ke, c, inj, dis in rows.tolist()))
            self._fh.flush()


# ----- the run -----------------------------------------------------------------
@contextlib.contextmanager
def collector_spared():
    """Spare the cyclic garbage collector the objects of a run's set-up.

    A fresh process holds about 10^5 objects once numba has started; a full collection,
    which Python triggers by itself once enough new objects pile up, traverses them all:
    43 ms in the middle of the demo's 0.28 s of run loop (measured with ``gc.callbacks``).
    On entry the collector is off (the set-up makes a bounded number of objects); the
    function yielded, called when the loop starts, freezes the objects that exist then
    (:func:`gc.freeze`, so the loop's collections see only what the loop makes) and turns
    the collector back on; on exit the frozen objects are given back to the collector.
    A process whose objects are already frozen by its owner keeps them so.
    """
    enabled, frozen = gc.isenabled(), False
    gc.disable()

    def loop_starts() -> None:
        nonlocal frozen
        if not frozen and not gc.get_freeze_count():
            gc.freeze()
            frozen = True
        if enabled:
            gc.enable()

    try:
        yield loop_starts
    finally:
        if frozen:
            gc.unfreeze()
        if enabled:
            gc.enable()


class _Run:
    """One run directory being written (fresh or resumed)."""

    def __init__(self, scene: Scene, out_dir, *, resume: bool, quiet: bool, debug_overlaps: bool):
        start = _time.perf_counter()
        self.rd = RunDir(out_dir)
        self.quiet = quiet
        if resume:
            ck = self._load_checkpoint()
        else:
            ck = None
            self.scene = scene
            self.rd.create()  # manifest.json is granlmp.runs's to write, not the engine's
            self.rd.write_scene(scene)
            pos, vel = initial_state(scene)
            self.sim = Simulation(params_from_scene(scene), pos, vel, debug_overlaps=debug_overlaps)
            self.sampler = SceneSampler.for_scene(scene)
            self.stop_index = 0
            self.last_stop_time = -math.inf
            self.window_start: dict | None = None
            self.wall_time_before = self.cpu_time_before = 0.0
            self.kernel_seconds = 0.0
            self.traj_offset = 0
            self.status_reason = None
        self.times, self.flags = stop_schedule(self.scene)
        if resume:
            self._check_progress()
        self.loop = StopLoop(self.sim, self.sampler, self.times, self.flags, self.stop_index)
        if ck is not None:
            try:
                self.loop.restore(ck["stop_loop"])
            except (SnapshotError, StateError) as err:
                raise RunError(f"cannot resume from {self.rd.path}: {err}") from None
        self.loop.warm_up()  # the compiled loop loaded before the clock of the run starts
        done = self.flags[:self.stop_index] & 1 != 0  # the time-series rows the checkpoint follows
        self.ts_writer = _Timeseries(self.rd.timeseries_file, resume_after=self.last_stop_time if resume else None,
                                     expected_times=self.times[:self.stop_index][done] if resume else None)
        self.traj = None
        if self.scene.measure.trajectory_interval > 0:
            path = check_output_path(self.rd.trajectory_file)
            held = path.stat().st_size if path.exists() else 0
            if resume and held < self.traj_offset:
                raise RunError(f"cannot resume from {self.rd.path}: {path.name} holds {held} bytes, the checkpoint "
                               f"follows {self.traj_offset} (frames lost); start again with --overwrite")
            if not resume:
                self.traj_offset = 0
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
            os.ftruncate(fd, self.traj_offset)  # the frames after the checkpoint (all, on a fresh run) dropped
            self.traj = open(fd, "ab")
        self.setup_seconds = _time.perf_counter() - start
        self.checkpoint_seconds = 0.0

    # ----- checkpoint ----------------------------------------------------------
    def _load_checkpoint(self) -> dict:
        """The run's state from ``checkpoint.npz`` (:mod:`granlmp.checkpoint`): data only,
        checked against the engine, the version, the scene and its checksum; returns it."""
        try:
            self.scene = self.rd.read_scene()
        except OSError as err:
            raise RunError(f"cannot resume from {self.rd.path}: {err}") from None
        try:
            ck = read_checkpoint(self.rd.checkpoint_file, engine=ENGINE_NAME, version=CHECKPOINT_VERSION,
                                 scene_sha256=scene_digest(self.scene), max_bytes=checkpoint_bound(self.scene))
            read_state(ck, "checkpoint", CHECKPOINT_VERSION, {
                "simulation": dict, "sampler": dict, "stop_loop": dict, "stop_index": int,
                "last_stop_time": float, "window_start": (dict, type(None)), "wall_time_s": float,
                "cpu_time_s": float, "kernel_seconds": float, "trajectory_offset": int})
            self.sim = Simulation.restore(params_from_scene(self.scene), ck["simulation"])
            self.sampler = SceneSampler.from_state(ck["sampler"])
            if ck["window_start"] is not None:
                # a checkpoint made before the far wall's tally: its far wall was elastic (exchanged 0)
                ck["window_start"].setdefault("energy_far_wall", 0.0)
                read_fields(ck["window_start"], "checkpoint window_start",
                            dict.fromkeys([*self.sim.counters(), "time"], (int, float)))
        except (CheckpointError, StateError, SnapshotError) as err:
            raise RunError(f"cannot resume from {self.rd.path}: {err}") from None
        self.stop_index = ck["stop_index"]
        self.last_stop_time = float(ck["last_stop_time"])
        self.window_start = ck["window_start"]
        self.wall_time_before = float(ck["wall_time_s"])
        self.cpu_time_before = float(ck["cpu_time_s"])
        self.kernel_seconds = float(ck["kernel_seconds"])
        self.traj_offset = ck["trajectory_offset"]
        self.status_reason = None
        return ck

    def _check_progress(self) -> None:
        """Where a restored run is against the scene's stops: the stop index in [0, S], the last
        stop's time that of the stop before it, the simulation's time between the two and every
        counter of time finite; RunError (one line naming the key and the bound) otherwise."""
        where, k, times = f"cannot resume from {self.rd.path}: checkpoint key", self.stop_index, self.times
        if not 0 <= k <= len(times):
            raise RunError(f"{where} 'stop_index' is {k}; allowed 0 <= stop_index <= {len(times)} (the scene's stops)")
        last = float(times[k - 1]) if k > 0 else -math.inf
        if self.last_stop_time != last:
            raise RunError(f"{where} 'last_stop_time' is {self.last_stop_time!r}; allowed {last!r}, the time of "
                           f"stop {k - 1} (the stop before 'stop_index')")
        t, next_stop = self.sim.time, float(times[k]) if k < len(times) else self.scene.total_time
        if not 0.0 <= t <= next_stop:  # the kernel never passes the stop it runs to
            raise RunError(f"{where} 'simulation' has time {t!r}; allowed 0 <= time <= {next_stop!r} (the next stop)")
        bad = [key for key, value in (self.window_start or {}).items() if not math.isfinite(value)]
        if bad:
            raise RunError(f"{where} 'window_start' [{bad[0]}] is {self.window_start[bad[0]]!r}; allowed finite")
        for key in ("wall_time_before", "cpu_time_before", "kernel_seconds"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) >= 0):
                raise RunError(f"{where} {key.replace('_before', '_s')!r} is {getattr(self, key)!r}; allowed "
                               "finite, >= 0")
        if self.traj_offset < 0:
            raise RunError(f"{where} 'trajectory_offset' is {self.traj_offset}; allowed >= 0")

    def checkpoint_state(self, wall_time: float, cpu_time: float) -> dict:
        """The run's state as plain data: the simulation's snapshot, the sampler's state, the
        stop loop's block sums not yet handed to the sampler, where the run is in its stops,
        the counters at the start of the sampling window, the time spent and the trajectory
        file's length."""
        return {"version": CHECKPOINT_VERSION, "simulation": self.sim.snapshot(),
                "sampler": self.sampler.state(), "stop_loop": self.loop.state(), "stop_index": self.stop_index,
                "last_stop_time": float(self.last_stop_time), "window_start": self.window_start,
                "wall_time_s": float(wall_time), "cpu_time_s": float(cpu_time),
                "kernel_seconds": float(self.kernel_seconds),
                "trajectory_offset": self.traj_offset}

    def write_checkpoint(self, wall_time: float, cpu_time: float) -> None:
        start = _time.perf_counter()
        write_checkpoint(self.rd.checkpoint_file, self.checkpoint_state(wall_time, cpu_time), engine=ENGINE_NAME,
                         version=CHECKPOINT_VERSION, scene_sha256=scene_digest(self.scene))
        self.checkpoint_seconds += _time.perf_counter() - start

    # ----- the interpreter's part of the stops -------------------------------------------
    def take_rows(self) -> None:
        """The loop's buffered time-series rows to timeseries.csv, its series rows to the sampler."""
        self.ts_writer.write_rows(self.loop.take_timeseries())
        self.loop.feed_series(self.sampler, self.scene.run.sample_interval)

    def python_stop(self) -> None:
        """The stop the loop is at, whose flags need the interpreter: the start of the sampling
        window (bit 8), then the compiled actions (bits 1, 2), then a trajectory frame (bit 4)."""
        sim, k = self.sim, self.loop.stop_index
        t, flags = float(self.times[k]), int(self.flags[k])
        if flags & 8:
            self.window_start = dict(sim.counters(), time=t)
            self.loop.set_window([self.window_start[key] for key in WALL_MOMENTA])
        self.loop.stop_actions(flags, t)
        if flags & 4:
            frame = Frame(time=t, length=self.scene.system.length, width=self.scene.system.width,
                          positions=sim.positions_at(t), velocities=sim.velocities())
            self.traj_offset += write_dump_frame(self.traj, frame)
        self.loop.stop_index = k + 1

    # ----- main loop -------------------------------------------------------------
    def run(self, stop_requested, every_stop: bool = False) -> str:
        """Advance to the end or until ``stop_requested()``; return 'complete' or 'interrupted'.

        ``stop_requested`` is asked at least every CHUNK_SECONDS, and with ``every_stop`` after
        every stop."""
        sim, loop = self.sim, self.loop
        self._clock = (_time.perf_counter(), _time.process_time())
        start = self._clock[0]
        last_progress = last_ckpt = start
        chunk = 20_000
        c_start = sim.counters()["collisions"]
        total = self.scene.total_time
        status = None
        block = self.scene.run.sampling_time / self.scene.run.blocks  # [time] of work per checkpoint
        ckpt_time = sim.time
        while status is None:
            t_call = _time.perf_counter()
            code = loop.run(chunk, 1 if every_stop else 0)
            spent = _time.perf_counter() - t_call
            self.kernel_seconds += spent
            if code == sampling.PYTHON_STOP:
                self.python_stop()
            elif code == core.WATCHDOG:
                self.status_reason = "watchdog"
                status = "interrupted"
            elif code == core.MAX_EVENTS:
                # aim at CHUNK_SECONDS per call, within [1e3, 1e7] events
                chunk = int(min(max(chunk * CHUNK_SECONDS / max(spent, 1e-4), 1e3), 1e7))
            self.take_rows()
            self._sync_stops()
            if code == sampling.ALL_DONE:
                return "complete"
            now = _time.perf_counter()
            if not self.quiet and now - last_progress > PROGRESS_SECONDS:
                rate = (sim.counters()["collisions"] - c_start) / (now - start)
                self.progress(sim.time, total, rate)
                last_progress = now
            if status is None and stop_requested():
                self.status_reason = "signal"
                status = "interrupted"
            if status is None and (now - last_ckpt > CHECKPOINT_SECONDS or (
                    sim.time - ckpt_time >= block and now - last_ckpt > CHECKPOINT_MIN_SECONDS)):
                self.write_checkpoint(*self.elapsed())
                last_ckpt, ckpt_time = _time.perf_counter(), sim.time
        return status

    def elapsed(self) -> tuple[float, float]:
        """Wall and CPU seconds [s] of the run loop, through every segment of the run."""
        wall, cpu = self._clock
        return (self.wall_time_before + _time.perf_counter() - wall,
                self.cpu_time_before + _time.process_time() - cpu)

    def _sync_stops(self) -> None:
        """The stop index and the time of the last stop done, from the loop."""
        self.stop_index = self.loop.stop_index
        if self.stop_index > 0:
            self.last_stop_time = float(self.times[self.stop_index - 1])

    def progress(self, t: float, total: float, rate: float) -> None:
        elapsed_rate = None
        line = f"reference: t = {t:.6g} / {total:.6g}, {rate:,.0f} collisions/s"
        if hasattr(self, "_progress_mark"):
            t0, w0 = self._progress_mark
            w = _time.perf_counter()
            if t > t0 and w > w0:
                elapsed_rate = (t - t0) / (w - w0)
        self._progress_mark = (t, _time.perf_counter())
        if elapsed_rate:
            line += f", ETA {(total - t) / elapsed_rate:,.0f} s"
        print(line, file=sys.stderr, flush=True)

    # ----- outputs ---------------------------------------------------------------
    def summary(self, status: str, wall_time: float, cpu_time: float) -> dict:
        sim, scene = self.sim, self.scene
        c = sim.counters()
        t_now = float(self.times[self.stop_index - 1]) if status == "complete" else sim.time
        w0 = self.window_start
        sampling = max(0.0, t_now - scene.run.equilibration_time) if w0 is not None else 0.0

        def window(key):
            return c[key] - w0[key] if w0 is not None else 0

        length, width = scene.system.length, scene.system.width
        # the far wall, its middle half and the side walls from the sampler's WallObservable
        # (total momentum over span x sampled time); the heated wall and the side walls'
        # middle halves, which it does not follow, from the counters.  On the middle half of
        # a wall, away from the corners, the normal stress is the bulk pressure (the whole-wall
        # averages carry corrections of order d/W from the layers next to the other walls)
        pressures = self.sampler.wall_pressures()
        p_heated = window("momentum_heated_wall") / (width * sampling) if sampling > 0 else math.nan
        p_side_mid = window("momentum_side_walls_mid") / (length * sampling) if sampling > 0 else math.nan
        out = {
            "engine": ENGINE_NAME,
            "engine_version": f"{ENGINE_VERSION} (numba {numba.__version__}, "
                              f"{'compiled' if JIT_ENABLED else 'interpreted'})",
            "seed": scene.run.seed,
            "status": status,
            "stop_reason": self.status_reason if status != "complete" else None,
            "wall_time_s": wall_time,
            "simulated_time": t_now,
            "sampling_time": sampling,
            "n_particles": scene.system.n_particles,
            "collisions_sampled": window("collisions"),
            "wall_hits_sampled": window("heated_wall_hits"),
            "energy_injected": window("energy_injected"),
            "energy_dissipated": window("energy_dissipated"),
            # the energy the far wall gave the disks in the window (< 0: it took heat); 0 unless thermal
            "energy_far_wall": window("energy_far_wall"),
            "pressure_far_wall": pressures["pressure_far_wall"],
            "pressure_side_walls": pressures["pressure_side_walls"],
            "pressure_heated_wall": p_heated,
            "pressure_far_wall_mid": pressures["pressure_far_wall_mid"],
            "pressure_side_walls_mid": p_side_mid,
            "collisions_per_second": c["collisions"] / wall_time if wall_time > 0 else math.nan,
            "events_per_second": c["events"] / wall_time if wall_time > 0 else math.nan,
            # the same per CPU second of the run loop (on a loaded machine, the wall clock also
            # measures the load)
            "cpu_time_s": cpu_time,
            "collisions_per_cpu_second": c["collisions"] / cpu_time if cpu_time > 0 else math.nan,
            # the same over the time spent in the compiled loop only (events and the stops'
            # compiled sampling; no output)
            "kernel_seconds": self.kernel_seconds,
            "kernel_collisions_per_second": (c["collisions"] / self.kernel_seconds
                                             if self.kernel_seconds > 0 else math.nan),
            # this process's time before the loop (placement, the compiled code loaded) and
            # writing checkpoints (inside wall_time_s) and outputs (after it)
            "setup_seconds": self.setup_seconds,
            "checkpoint_seconds": self.checkpoint_seconds,
            "tc": scene.reference.tc,
            "tc_collisions": c["tc_collisions"],
            "tc_collisions_sampled": window("tc_collisions"),
            "events": c["events"],
            "collisions": c["collisions"],
            "cell_crossings": c["cell_crossings"],
            "stale_events": c["stale_events"],
            "heated_wall_hits": c["heated_wall_hits"],
            "far_wall_hits_sampled": window("far_wall_hits"),
            "side_wall_hits_sampled": window("side_wall_hits"),
            "energy_injected_total": c["energy_injected"],
            "energy_dissipated_total": c["energy_dissipated"],
            "energy_far_wall_total": c["energy_far_wall"],
            "kinetic_energy": sim.kinetic_energy(),
            "cells": list(sim.grid),
            "compiled": JIT_ENABLED,
        }
        if sim.debug_overlaps:
            out["max_overlap"] = c["max_overlap"]
        if scene.measure.trajectory_interval > 0:
            out["trajectory_time_unit"] = DUMP_TIME_UNIT
        return out

    def write_results(self, status: str, wall_time: float, cpu_time: float) -> dict:
        start = _time.perf_counter()
        self.take_rows()
        if status == "complete":
            self.loop.hand_over(self.sampler)
            results = self.sampler
        else:  # the checkpoint keeps the block sums unmerged (see StopLoop.hand_over)
            results = SceneSampler.from_state(self.sampler.state())
            self.loop.hand_over(results, keep=True)
        self.ts_writer.close()
        if self.traj is not None:
            self.traj.close()
        try:
            self.rd.write_profiles(results.profile_columns())
        except NotComputedError:
            pass  # interrupted before the first sample: no profiles yet
        if self.scene.measure.velocity_histograms:
            try:
                arrays = results.histogram_arrays()
            except NotComputedError:
                arrays = None
            if arrays is not None:
                self.rd.write_histograms(arrays)
        self.write_checkpoint(wall_time, cpu_time)
        summary = self.summary(status, wall_time, cpu_time)
        summary.update(results.scalars())
        steady = steady_state_fields(self.rd.read_timeseries(), self.scene.run.equilibration_time,
                                     self.scene.run.blocks)
        summary["output_seconds"] = _time.perf_counter() - start
        self.rd.write_summary(summary, steady)
        return summary


def write_dump_frame(fh, frame: Frame) -> int:
    """Append one LAMMPS ``dump custom`` frame (id type x y z vx vy vz radius, z = 0, radius d/2, as
    LAMMPS's granular dumps name it for OVITO and ASE); return bytes written.

    The box is [0, L] x [0, W] x [-0.5, 0.5], boundaries ``ff ff pp``; the step is
    round(t / DUMP_TIME_UNIT).
    """
    n = frame.n_particles
    head = (f"ITEM: TIMESTEP\n{int(round(frame.time / DUMP_TIME_UNIT))}\n"
            f"ITEM: NUMBER OF ATOMS\n{n}\n"
            f"ITEM: BOX BOUNDS ff ff pp\n0 {frame.length!r}\n0 {frame.width!r}\n-0.5 0.5\n"
            "ITEM: ATOMS id type x y z vx vy vz radius\n")
    buf = io.StringIO()
    buf.write(head)
    table = np.column_stack([frame.positions, frame.velocities])
    np.savetxt(buf, table, fmt="%.17g")
    rows = buf.getvalue().split("\n")
    body = rows[-n - 1:-1]  # the n table rows
    lines = [f"{k + 1} 1 {x} {y} 0 {vx} {vy} 0 0.5" for k, (x, y, vx, vy) in
             enumerate(row.split(" ") for row in body)]
    data = (head + "\n".join(lines) + "\n").encode()
    fh.write(data)
    fh.flush()
    return len(data)


def run_scene(scene: Scene | None, out_dir, *, resume: bool = False, quiet: bool = False,
              debug_overlaps: bool = False, _stop_requested=None) -> dict:
    """Run ``scene`` with the exact event-driven engine and write the run directory ``out_dir``.

    Parameters
    ----------
    scene : Scene
        Ignored with ``resume=True`` (the scene is read from ``out_dir``).
    out_dir : str or Path
    resume : bool
        Continue the interrupted run in ``out_dir`` from its checkpoint.
    quiet : bool
        No progress lines on stderr.
    debug_overlaps : bool
        Check every event for overlaps; the summary then has ``max_overlap`` [length].

    Returns
    -------
    dict
        The summary (also written to ``summary.json``).

    Raises
    ------
    RunError
        The watchdog stopped the run (the run directory and checkpoint are written
        first), or the checkpoint cannot be read.

    SIGINT and SIGTERM end the run cleanly: outputs and a checkpoint are written
    with ``status = "interrupted"``; ``resume=True`` then continues to the same
    result as an uninterrupted run.
    """
    out_dir = Path(out_dir)
    if scene is None and not resume:
        raise ValueError("run_scene needs a scene unless resume=True")
    checkpoint = RunDir(out_dir).checkpoint_file
    if resume and not checkpoint.exists():
        older = " (checkpoint.pkl of an older version is not read)" if (out_dir / "checkpoint.pkl").exists() else ""
        raise RunError(f"cannot resume: no {checkpoint.name} in {out_dir}{older}")
    with collector_spared() as loop_starts:
        run = _Run(scene, out_dir, resume=resume, quiet=quiet, debug_overlaps=debug_overlaps)
        received: list[int] = []

        def handler(signum, _frame):
            received.append(signum)

        previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                previous[sig] = signal.signal(sig, handler)
            except ValueError:  # not the main thread: no signal handling
                pass

        def stop_requested() -> bool:
            return bool(received) or (_stop_requested is not None and _stop_requested(run.sim))

        try:
            loop_starts()
            status = run.run(stop_requested, every_stop=_stop_requested is not None)
            summary = run.write_results(status, *run.elapsed())
        finally:
            for sig, old in previous.items():
                signal.signal(sig, old)
    if not quiet and status == "interrupted":
        print(f"reference: interrupted at t = {run.sim.time:.6g}; continue with --resume",
              file=sys.stderr, flush=True)
    if run.status_reason == "watchdog":
        sc = run.scene.reference
        raise RunError(f"watchdog: {sc.watchdog_events} consecutive events advanced time by less than "
                       f"{sc.watchdog_window:g} at t = {run.sim.time:.9g} (inelastic collapse?); "
                       f"checkpoint written to {out_dir}; raise reference.tc (now {sc.tc:g})")
    return summary
