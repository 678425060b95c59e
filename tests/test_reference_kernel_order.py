"""The Z-order re-sort of the stored disks (Simulation.resort): storage changes, the run does not."""

import numpy as np
import pytest

import granlmp.reference
from benchmarks.reference_rates import bench_scene, new_simulation
from granlmp.scene import load_scene
from reference_sim import core, simulation
from reference_sim.simulation import _KERNEL_ORDER, morton_code


def _advance(sim, t):
    flights = []
    while sim.advance(t, 10 ** 12) == core.FLUSH_FLIGHTS:
        flights.append(sim.take_flights())
    flights.append(sim.take_flights())
    return [np.concatenate(f) for f in zip(*flights)]


def test_morton_code_interleaves_the_bits():
    assert morton_code(np.array([0, 1, 0, 1, 2, 3]), np.array([0, 0, 1, 1, 0, 3])).tolist() == [0, 1, 2, 3, 4, 15]


@pytest.mark.parametrize("n, kw", [(300, {"restitution": 1.0, "kind": "specular"}), (400, {})])
def test_resorted_run_is_the_unsorted_one_bit_for_bit(n, kw):
    # permutations (Z-order and random) between slices: same positions and velocities in the
    # initial state's order, same counters and accumulators, the same flights (their order can
    # differ where two events fall at the same time: the tree breaks such ties by storage row)
    scene = bench_scene(n, **kw)
    a, b = new_simulation(scene), new_simulation(scene)
    rng = np.random.default_rng(7)
    for k in range(6):
        b.resort(None if k % 2 == 0 else rng.permutation(n))
        fa, fb = _advance(a, 3.0 * (k + 1)), _advance(b, 3.0 * (k + 1))
        order_a, order_b = np.lexsort(fa), np.lexsort(fb)
        for x, y in zip(fa, fb):
            assert np.array_equal(x[order_a], y[order_b])
    assert a.counters()["collisions"] > 15 * n
    assert np.array_equal(a.positions_at(a.time), b.positions_at(b.time))
    assert np.array_equal(a.velocities(), b.velocities())
    assert a.counters() == b.counters()
    assert a.kinetic_energy() == b.kinetic_energy()  # summed in the order of construction (sum_order)
    ca, cb = a.kernel_arrays(), b.kernel_arrays()
    for k in ("acc", "cnt", "stress"):
        assert np.array_equal(ca[k], cb[k]), k
    assert np.array_equal(b.inverse_order[b.order], np.arange(n))


def test_resort_keeps_every_disk_with_its_events_and_the_energy():
    sim = new_simulation(bench_scene(500, restitution=1.0, kind="specular"))
    _advance(sim, 5.0)
    e0 = sim.kinetic_energy()
    st = sim.kernel_arrays()
    before = {k: np.asarray(st[k]).copy() for k in ("coll_t", "cross_t", "partner", "tloc")}
    scene_rows = sim.order.copy()
    perm = sim.resort()
    assert sorted(perm.tolist()) == list(range(500))
    assert np.array_equal(sim.order, scene_rows[perm])
    # the disk at new row k is the old row perm[k], its partner renumbered
    assert np.array_equal(st["coll_t"], before["coll_t"][perm])
    p_old = before["partner"][perm]
    assert np.array_equal(st["partner"], np.where(p_old >= 0, np.argsort(perm)[np.maximum(p_old, 0)], p_old))
    # the tree's winner is the earliest pending event; the cell lists hold every disk once
    m = int(st["iprm"][core.I_TREE])
    assert st["key"][1] == np.minimum(st["coll_t"], st["cross_t"]).min()
    seen = []
    for c in range(len(st["head"])):
        j = st["head"][c]
        while j >= 0:
            seen.append(j)
            assert st["cx"][j] * sim.grid[1] + st["cy"][j] == c
            j = st["nxt"][j]
    assert sorted(seen) == list(range(500))
    # and the stored order follows the Z-order of the cells
    codes = morton_code(np.asarray(st["cx"]), np.asarray(st["cy"]))
    assert np.all(np.diff(codes.astype(np.float64)) >= 0)
    _advance(sim, 10.0)
    assert sim.kinetic_energy() == pytest.approx(e0, rel=1e-12)  # r = 1, specular walls
    assert m >= 500


def test_a_run_with_frequent_resorts_writes_the_same_outputs(tmp_path, monkeypatch):
    # the full engine (stop loop, samples in the initial state's order, flights, trajectory):
    # the same files bit for bit when the disks are re-sorted every half collision per disk
    scene = load_scene("tests/scenes/reliability_tiny.toml").with_overrides(
        {"measure.mean_free_path": True, "measure.trajectory_interval": 2.0})
    monkeypatch.setattr(simulation, "RESORT_MIN_N", 1)  # both runs sum over the disks in scene order
    monkeypatch.setattr(simulation, "RESORT_PER_DISK", 1e9)  # never due
    plain = granlmp.reference.run_scene(scene, tmp_path / "plain", quiet=True)
    calls = []
    resort = simulation.Simulation.resort
    monkeypatch.setattr(simulation, "RESORT_PER_DISK", 0.5)
    monkeypatch.setattr(simulation.Simulation, "resort", lambda self, perm=None: calls.append(1) or resort(self, perm))
    sorted_ = granlmp.reference.run_scene(scene, tmp_path / "sorted", quiet=True)
    assert len(calls) > 10
    timing = {k for k in plain if "second" in k or k.endswith("_s")}  # wall-clock rates and durations
    assert {k: v for k, v in plain.items() if k not in timing} == {k: v for k, v in sorted_.items() if k not in timing}
    # (the checkpoint holds the state in storage order: it differs, and restores to the same run)
    names = sorted(p.name for p in (tmp_path / "plain").iterdir()
                   if p.suffix in (".csv", ".npz", ".npy") and not p.name.startswith("checkpoint"))
    assert "profiles.csv" in names
    for name in names:
        assert (tmp_path / "plain" / name).read_bytes() == (tmp_path / "sorted" / name).read_bytes(), name


def test_resort_schedule_starts_at_resort_min_n():
    assert new_simulation(bench_scene(200)).resort_period == 0
    assert simulation.RESORT_MIN_N > 200
    assert set(simulation._PER_DISK) <= set(_KERNEL_ORDER)
