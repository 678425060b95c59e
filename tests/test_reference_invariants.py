"""reference_sim, tiers 2 and 3: invariants and brute-force cross-checks.

Invariants hold to round-off: no overlap (checked at every event in debug mode),
energy conservation at r = 1 with specular walls, the energy budget
E(t) - E(0) = injected - dissipated, particle count.  The cell list and event
queue are checked against an all-pairs search of the next collision.
"""

import math

import numpy as np
import pytest

from granlmp.placement import initial_state
from granlmp.scene import scene_from_dict
from reference_sim import core
from granlmp.reference import params_from_scene
from reference_sim.simulation import Simulation, cell_grid, cell_width


def make(n, length, width, restitution, kind="thermal", tc=0.0, seed=3, placement="auto"):
    scene = scene_from_dict({
        "name": "invariants",
        "system": {"n_particles": n, "length": length, "width": width, "restitution": restitution,
                   "placement": placement},
        "heated_wall": {"kind": kind},
        "run": {"seed": seed, "equilibration_time": 0.0, "sampling_time": 10.0, "sample_interval": 1.0,
                "blocks": 2},
        "measure": {"mean_free_path": True},
        "reference": {"tc": tc},
    })
    pos, vel = initial_state(scene)
    return scene, pos, vel


def all_pairs_min_distance(pos):
    d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
    d[np.diag_indices(len(pos))] = np.inf
    return d.min()


@pytest.mark.parametrize("length,width,n,restitution", [
    (20.0, 20.0, 180, 0.9),    # area fraction 0.35
    (14.0, 14.0, 150, 0.5),    # dense (0.60, lattice start), strongly inelastic
    (1330.0, 3.0, 300, 0.95),  # the paper's long thin box, shortened in W
    (3.0, 300.0, 80, 0.95),    # tall box
])
def test_no_overlap_at_any_event(length, width, n, restitution):
    # debug mode measures, at every event, the overlap of the disks involved with every
    # other disk and wall; exact dynamics leaves only round-off (< 1e-9 d)
    scene, pos, vel = make(n, length, width, restitution, tc=1e-6)
    sim = Simulation(params_from_scene(scene), pos, vel, debug_overlaps=True)
    t = 0.0
    for _ in range(20):
        t += 0.5
        while sim.advance(t, 10 ** 8) != core.DONE:
            sim.take_flights()
        p = sim.positions_at(t)
        assert p.shape == (n, 2)  # particle count conserved
        assert all_pairs_min_distance(p) > 1.0 - 1e-9
        assert (p[:, 0] >= 0.5 - 1e-9).all() and (p[:, 0] <= length - 0.5 + 1e-9).all()
        assert (p[:, 1] >= 0.5 - 1e-9).all() and (p[:, 1] <= width - 0.5 + 1e-9).all()
    c = sim.counters()
    assert c["collisions"] > 100
    assert c["max_overlap"] < 1e-9


def test_energy_conserved_elastic_specular():
    # r = 1 and all walls specular: the kinetic energy is a constant of the motion;
    # ~10^5 collisions accumulate relative round-off ~1e-16 each, random-walk ~1e-13
    scene, pos, vel = make(300, 30.0, 30.0, 1.0, kind="specular")
    sim = Simulation(params_from_scene(scene), pos, vel)
    e0 = sim.kinetic_energy()
    while sim.advance(300.0, 10 ** 9) != core.DONE:
        sim.take_flights()
    assert sim.counters()["collisions"] > 50_000
    assert sim.kinetic_energy() == pytest.approx(e0, rel=1e-11)
    assert sim.counters()["energy_dissipated"] == 0.0 and sim.counters()["energy_injected"] == 0.0


def test_energy_budget_inelastic_thermal():
    # E(t) - E(0) = energy injected at the heated wall - energy dissipated, to round-off
    scene, pos, vel = make(300, 40.0, 15.0, 0.8, kind="thermal", tc=1e-6)
    sim = Simulation(params_from_scene(scene), pos, vel)
    e0 = sim.kinetic_energy()
    for t in (20.0, 60.0, 100.0):
        while sim.advance(t, 10 ** 9) != core.DONE:
            sim.take_flights()
        c = sim.counters()
        assert sim.kinetic_energy() - e0 == pytest.approx(c["energy_injected"] - c["energy_dissipated"],
                                                          abs=1e-9 * (e0 + c["energy_dissipated"]))
    assert sim.counters()["heated_wall_hits"] > 20 and sim.counters()["energy_dissipated"] > 100


def brute_next_time(pos, vel, length, width):
    """Earliest disk-disk or wall contact by an all-pairs search (approaching pairs only)."""
    best = np.inf
    n = len(pos)
    for i in range(n):
        for j in range(i + 1, n):
            dr, dv = pos[i] - pos[j], vel[i] - vel[j]
            b = dr @ dv
            if b >= 0:
                continue
            a, c = dv @ dv, dr @ dr - 1.0
            disc = b * b - a * c
            if disc > 0:
                best = min(best, max((-b - math.sqrt(disc)) / a, 0.0))
        for k, hi in ((0, length), (1, width)):
            if vel[i, k] < 0:
                best = min(best, (0.5 - pos[i, k]) / vel[i, k])
            elif vel[i, k] > 0:
                best = min(best, (hi - 0.5 - pos[i, k]) / vel[i, k])
    return best


def test_event_queue_matches_all_pairs_search():
    # At each step the next real event (collision or wall) that the cell list, the
    # lazy invalidation and the tournament tree produce is the one an all-pairs search
    # finds; crossings and stale events in between change no velocity.
    length, width = 9.0, 7.0
    scene, pos, vel = make(30, length, width, 0.9, kind="specular")
    sim = Simulation(params_from_scene(scene), pos, vel)
    for _ in range(150):
        t0 = sim.time
        p, v = sim.positions_at(t0), sim.velocities()
        expected = t0 + brute_next_time(p, v, length, width)
        before = sim.counters()
        real = 0
        while real == 0:
            sim.advance(np.inf, 1)
            c = sim.counters()
            real = (c["collisions"] + c["far_wall_hits"] + c["side_wall_hits"] + c["heated_wall_hits"]
                    - before["collisions"] - before["far_wall_hits"] - before["side_wall_hits"]
                    - before["heated_wall_hits"])
        assert real == 1
        assert sim.time == pytest.approx(expected, abs=1e-10)


def test_cells_fit_awkward_boxes():
    # cells at least one diameter (and the target width) wide, as many as fit
    for target in (1.0, cell_width(0.38), cell_width(0.0128), cell_width(0.0)):
        assert target >= 1.0
        for extent in (1.5, 2.0, 3.0, 88.0, 1330.0, 2000.0):
            n, w = cell_grid(extent, target)
            assert w >= 1.0 and (w >= target or n == 1)
            assert n * w == pytest.approx(extent)
            assert n == 1 or extent / (n + 1) < target  # one more cell would be too narrow
    assert cell_width(0.38) == pytest.approx(1.026, abs=1e-3)  # area fraction 0.3: ~1 d
    assert cell_width(0.0128) == pytest.approx(5.59, abs=1e-2)  # area fraction 0.01


def test_kernel_returns_leave_the_trajectory_unchanged():
    # stopping the kernel every few events (as signals, progress and flushing do)
    # gives bit-identical states
    scene, pos, vel = make(100, 15.0, 15.0, 0.9, kind="thermal", tc=1e-6)
    a = Simulation(params_from_scene(scene), pos, vel)
    b = Simulation(params_from_scene(scene), pos, vel)
    while a.advance(30.0, 10 ** 9) != core.DONE:
        a.take_flights()
    while b.advance(30.0, 37) != core.DONE:
        b.take_flights()
    np.testing.assert_array_equal(a.positions_at(30.0), b.positions_at(30.0))
    np.testing.assert_array_equal(a.velocities(), b.velocities())
