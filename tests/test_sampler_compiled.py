"""The reference engine's compiled stops (reference_sim.sampling) against the Python observables.

The same frames fed both ways give the same block sums: the profile sums, histogram counts,
collisional transfer and bulk counts bit for bit, the moments, the bulk's v^2 and the
series derived from them to round-off (numpy sums those pairwise).  A whole run equals the
run of the observables' ``update(frame)`` at every stop, replayed on the same trajectory;
the vectorised stop schedule and time-series rows equal the ones they replace.
"""

import csv
import io
import math

import numpy as np
import pytest

import granlmp.reference
import granlmp.runs
from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.checkpoint import read_checkpoint, scene_digest, write_checkpoint
from granlmp.placement import initial_state
from granlmp.rundir import RunDir, TimeseriesWriter
from granlmp.scene import scene_from_dict
from reference_sim import core, sampling
from granlmp.reference import params_from_scene
from granlmp.reference.engine import CHECKPOINT_VERSION, WALL_MOMENTA, _Timeseries, stop_schedule
from reference_sim.simulation import Simulation


def _scene(run=None, **measure):
    return scene_from_dict({
        "name": "compiled-sampler",
        "system": {"n_particles": 150, "length": 24.0, "width": 11.0, "restitution": 0.9},
        "run": {"seed": 4, "equilibration_time": 3.0, "sampling_time": 12.0, "sample_interval": 0.5,
                "blocks": 4, **(run or {})},
        "measure": {"bins": 12, "mean_free_path": True, "velocity_histograms": True,
                    "histogram_positions": [0.0, 0.2, 0.55, 1.0], "histogram_width": 0.15,
                    "velocity_bins": 16, "velocity_max": 2.0, **measure},
    })


def _assert_same_blocks(a, b, rtol=0.0):
    assert sorted(a.blocks) == sorted(b.blocks)
    for key in a.blocks:
        if rtol:
            np.testing.assert_allclose(a.blocks[key], b.blocks[key], rtol=rtol, atol=0.0, err_msg=str(key))
        else:
            np.testing.assert_array_equal(a.blocks[key], b.blocks[key], err_msg=str(key))


def _assert_same_series(a, b, rtol):
    """Two Blocking series of the same samples: the same levels, sums to ``rtol``."""
    assert len(a.levels) == len(b.levels)
    for la, lb in zip(a.levels, b.levels):
        assert la["n"] == lb["n"]
        for key in ("s1", "s2", "lag", "first", "last"):
            np.testing.assert_allclose(la[key], lb[key], rtol=rtol, atol=0.0, err_msg=key)


def test_samples_give_the_sums_of_the_observables_updates():
    # the state of a short run, sampled at several times in every block (the kernel stopped
    # at t = 3.7; positions at later times are its lazy positions r + v (t - tloc), as both
    # sides read them); the collisional transfer of each interval is the same random array
    scene = _scene()
    sim = Simulation(params_from_scene(scene), *initial_state(scene))
    assert sim.advance(3.7, 10 ** 8) == core.DONE
    times, flags = stop_schedule(scene)
    compiled, python = SceneSampler.for_scene(scene), SceneSampler.for_scene(scene)
    loop = sampling.StopLoop(sim, compiled, times, flags)
    start = [4.0, 1.5, 9.0]  # the walls' momenta at the start of the sampling window
    loop.set_window(start)
    acc, stress = sim.kernel_arrays()["acc"], sim.kernel_arrays()["stress"]
    rng = np.random.default_rng(2)
    sample_times = np.sort(rng.uniform(3.7, 15.0, 40))
    for t in sample_times:
        transfer = rng.exponential(1.0, scene.measure.bins)
        stress[:] = transfer
        for i, k in enumerate((core.A_MOM_FAR, core.A_MOM_FAR_MID, core.A_MOM_SIDE)):
            acc[k] += rng.exponential(2.0) + start[i] * (t == sample_times[0])
        loop.stop_actions(3, t)
        assert not np.any(stress)  # the interval's transfer went to the block sums
        python.sample(Frame(time=t, length=scene.system.length, width=scene.system.width,
                            positions=sim.positions_at(t), velocities=sim.velocities()))
        python.add_collisional_stress_bins(transfer, t)
        python.add_wall_momentum(t, scene.run.sample_interval,
                                 [acc[k] - start[i] for i, k in
                                  enumerate((core.A_MOM_FAR, core.A_MOM_FAR_MID, core.A_MOM_SIDE))],
                                 cumulative=True)
    rows = loop.take_timeseries()
    assert rows.shape == (40, 6)
    np.testing.assert_array_equal(rows[:, 0], sample_times)
    for r, t in zip(rows, sample_times):
        ke = sim.kinetic_energy()
        assert r[2] == pytest.approx(ke, rel=1e-14) and r[1] == pytest.approx(ke / sim.n, rel=1e-14)
    loop.feed_series(compiled, scene.run.sample_interval)
    loop.hand_over(compiled)
    assert not any(np.any(loop.arrays[k]) for k in sampling.BLOCK_SUMS)  # handed over once
    # profiles, histogram counts, stress and bulk counts: bit for bit
    assert compiled.profiles.acc.n_blocks == 4
    _assert_same_blocks(compiled.profiles.acc, python.profiles.acc)
    _assert_same_blocks(compiled.histograms.acc, python.histograms.acc)
    _assert_same_blocks(compiled.stress.acc, python.stress.acc)
    assert compiled.histograms.acc.totals()["vx_counts"][[0, 3]].sum() > 0  # the edge slabs saw disks
    for key in python.bulk.acc.blocks:
        np.testing.assert_array_equal(compiled.bulk.acc.blocks[key][:2], python.bulk.acc.blocks[key][:2])
    # moments and the bulk's v^2: to round-off
    _assert_same_blocks(compiled.histograms.moments, python.histograms.moments, rtol=1e-13)
    _assert_same_blocks(compiled.bulk.acc, python.bulk.acc, rtol=1e-13)
    _assert_same_series(compiled.bulk.series[4], python.bulk.series[4], rtol=1e-12)
    _assert_same_series(compiled.walls.series[4], python.walls.series[4], rtol=1e-12)
    np.testing.assert_allclose(compiled.walls.total_momentum, python.walls.total_momentum, rtol=1e-14)
    assert compiled.walls.total_duration == python.walls.total_duration == 40 * 0.5
    np.testing.assert_allclose(compiled.bulk_now, python.bulk_now, rtol=1e-13)
    for name, value in python.profile_columns().items():
        np.testing.assert_allclose(compiled.profile_columns()[name], value, rtol=1e-12, equal_nan=True, err_msg=name)


def test_flights_are_binned_by_the_block_of_their_end_time():
    # flights of random start, length and end time (at block edges too) through the kernel's
    # buffer and bin_flights, against FlightObservable.update_flights
    scene = _scene()
    sim = Simulation(params_from_scene(scene), *initial_state(scene))
    loop = sampling.StopLoop(sim, SceneSampler.for_scene(scene), *stop_schedule(scene))
    rng = np.random.default_rng(5)
    n = 500
    start_x = np.concatenate([rng.uniform(0.5, 23.5, n - 4), [0.5, 23.5, 12.0, 2.0]])
    lengths = rng.exponential(1.5, n)
    edges = 3.0 + 3.0 * np.arange(5)  # block edges of the sampling window
    end_t = np.concatenate([rng.uniform(3.0, 15.0, n - 4), edges[[0, 1, 2, 4]]])
    st = sim.kernel_arrays()
    st["buf_x"][:n], st["buf_len"][:n], st["buf_t"][:n] = start_x, lengths, end_t
    st["cnt"][core.C_FLIGHTS] = n
    a = loop.arrays
    sampling.bin_flights(st["buf_x"], st["buf_len"], st["buf_t"], st["cnt"], a["sp"], a["si"], a["b_flights"])
    assert st["cnt"][core.C_FLIGHTS] == 0
    compiled, python = SceneSampler.for_scene(scene), SceneSampler.for_scene(scene)
    loop.hand_over(compiled)
    python.add_flights(start_x, lengths, end_t)
    assert compiled.profiles.acc.n_blocks == 0  # flights alone: no frame was added
    assert sorted(compiled.flights.acc.blocks) == sorted(python.flights.acc.blocks)
    for key, value in python.flights.acc.blocks.items():
        np.testing.assert_array_equal(compiled.flights.acc.blocks[key][0], value[0])
        np.testing.assert_allclose(compiled.flights.acc.blocks[key][1], value[1], rtol=1e-13)


def _replay(scene) -> SceneSampler:
    """The run of ``scene`` with the observables' update(frame) at each stop (the engine's
    earlier driver, in the interpreter): the same trajectory, the sums of the Python side."""
    sim = Simulation(params_from_scene(scene), *initial_state(scene))
    sampler = SceneSampler.for_scene(scene)
    window = None
    for t, flags in zip(*stop_schedule(scene)):
        while sim.advance(t, 10 ** 9) != core.DONE:
            sampler.add_flights(*sim.take_flights())
        sampler.add_flights(*sim.take_flights())
        c = sim.counters()
        if flags & 8:
            window = dict(c)
        if flags & 2:
            sampler.sample(Frame(time=t, length=scene.system.length, width=scene.system.width,
                                 positions=sim.positions_at(t), velocities=sim.velocities()))
            stress = np.array(sim.kernel_arrays()["stress"], dtype=float)
            sim.kernel_arrays()["stress"][:] = 0.0
            sampler.add_collisional_stress_bins(stress, t)
            sampler.add_wall_momentum(t, scene.run.sample_interval, [c[k] - window[k] for k in WALL_MOMENTA],
                                      cumulative=True)
    return sampler


def test_a_run_equals_the_observables_updates_on_its_trajectory(tmp_path):
    scene = _scene()
    summary = granlmp.reference.run_scene(scene, tmp_path, quiet=True)
    replayed = _replay(scene)
    prof = RunDir(tmp_path).read_profiles()
    for name, value in replayed.profile_columns().items():
        if name in prof:
            np.testing.assert_allclose(prof[name], value, rtol=1e-12, atol=1e-15, equal_nan=True, err_msg=name)
    assert np.isfinite(prof["mean_free_path"][1:-1]).all()
    hist = np.load(tmp_path / "velocity_hist.npz")
    for name, value in replayed.histogram_arrays().items():
        np.testing.assert_allclose(hist[name], np.nan_to_num(np.asarray(value, dtype=float)), rtol=1e-12,
                                   atol=1e-15, err_msg=name)
    for name, value in {**replayed.scalars(), **replayed.wall_pressures()}.items():
        assert summary[name] == pytest.approx(value, rel=1e-10, abs=1e-14), name


def _old_stop_schedule(scene):
    """The schedule as the engine built it before (a dict of stops keyed by round(t 1e9))."""
    run, total, dt = scene.run, scene.total_time, scene.run.sample_interval
    stops = {}

    def add(t, flag):
        k = round(t * 1e9)
        t0, f0 = stops.get(k, (t, 0))
        stops[k] = (t0, f0 | flag)

    for k in range(int(math.floor(total / dt + 1e-9)) + 1):
        add(k * dt, 1)
    for k in range(1, scene.n_samples + 1):
        add(scene.sample_time(k), 2)
    if scene.measure.trajectory_interval > 0:
        ti = scene.measure.trajectory_interval
        for k in range(int(math.floor(total / ti + 1e-9)) + 1):
            add(k * ti, 4)
    add(run.equilibration_time, 8)
    add(total, 16)
    keys = sorted(stops)
    return np.array([stops[k][0] for k in keys]), np.array([stops[k][1] for k in keys], dtype=np.int64)


@pytest.mark.parametrize("run, trajectory", [
    ({"equilibration_time": 3.0, "sampling_time": 12.0, "sample_interval": 0.5}, 0.0),
    ({"equilibration_time": 0.7, "sampling_time": 9.3, "sample_interval": 0.3}, 1.1),
    ({"equilibration_time": 0.0, "sampling_time": 10.0, "sample_interval": 0.1}, 0.2),
])
def test_stop_schedule_is_the_one_it_replaces(run, trajectory):
    scene = _scene(run, trajectory_interval=trajectory)
    times, flags = stop_schedule(scene)
    old_times, old_flags = _old_stop_schedule(scene)
    np.testing.assert_array_equal(times, old_times)
    np.testing.assert_array_equal(flags, old_flags)
    assert flags[-1] & 16 and np.all(np.diff(times) > 0)


def test_timeseries_rows_are_the_writers_text(tmp_path):
    rng = np.random.default_rng(1)
    rows = np.column_stack([np.arange(50) * 0.1, rng.uniform(size=50), rng.exponential(size=(50,)) * 1e6,
                            rng.integers(0, 2 ** 40, 50), rng.standard_normal(50) * 1e-9, rng.uniform(size=50)])
    with TimeseriesWriter(tmp_path / "a.csv") as one:
        for r in rows:
            one.write(*r)
    batch = _Timeseries(tmp_path / "b.csv")
    batch.write_rows(rows[:17])
    batch.write_rows(rows[17:17])
    batch.write_rows(rows[17:])
    batch.close()
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert len(list(csv.reader(io.StringIO((tmp_path / "b.csv").read_text())))) == 51


def test_a_checkpoint_of_block_sums_of_the_wrong_shape_is_refused(tmp_path, capsys):
    from granlmp import cli

    scene = _scene()
    granlmp.reference.run_scene(scene, tmp_path, quiet=True, _stop_requested=lambda sim: sim.time > 8.2)
    granlmp.runs.write_manifest(RunDir(tmp_path), scene, "reference")  # as granlmp.run writes it when a run starts
    path = RunDir(tmp_path).checkpoint_file
    state = read_checkpoint(path, engine="reference", version=CHECKPOINT_VERSION)
    state["stop_loop"]["b_prof"] = state["stop_loop"]["b_prof"][:, :, :-1]
    write_checkpoint(path, state, engine="reference", version=CHECKPOINT_VERSION, scene_sha256=scene_digest(scene))
    assert cli.main(["run", "--resume", "--out", str(tmp_path), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'b_prof' has shape" in err, err
