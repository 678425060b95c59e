"""reference_sim, tier 1: collisions, walls and the heated wall against closed forms.

These drive :class:`reference_sim.simulation.Simulation` directly with hand-made
states (two disks, one disk), so each number below follows from the model.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from granlmp.scene import scene_from_dict
from granlmp.reference import params_from_scene
from reference_sim.simulation import Simulation


def tiny_scene(n, length=10.0, width=10.0, restitution=1.0, kind="specular", **heated):
    return scene_from_dict({
        "name": "mechanics",
        "system": {"n_particles": n, "length": length, "width": width, "restitution": restitution},
        "heated_wall": {"kind": kind, **heated},
        "run": {"equilibration_time": 0.0, "sampling_time": 10.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": False},
        "reference": {"tc": 0.0},
    })


def two_disks(restitution, pos, vel):
    scene = tiny_scene(2, restitution=restitution)
    return Simulation(params_from_scene(scene), np.array(pos, float), np.array(vel, float))


@pytest.mark.parametrize("restitution", [1.0, 0.8, 0.0])
def test_head_on_collision(restitution):
    # Disks at x = 3 and 6 closing at speed 2 touch (distance 1) at t = 1; the paper's
    # matrix gives v1' = ((1-r) v1 + (1+r) v2)/2 = -r, v2' = +r, and loses (1/4)(1-r^2) 2^2.
    sim = two_disks(restitution, [[3.0, 5.0], [6.0, 5.0]], [[1.0, 0.0], [-1.0, 0.0]])
    assert sim.advance(1.5, 10_000) == 0
    c = sim.counters()
    assert c["collisions"] == 1
    v = sim.velocities()
    np.testing.assert_allclose(v, [[-restitution, 0.0], [restitution, 0.0]], atol=1e-14)
    np.testing.assert_allclose(sim.positions_at(1.5), [[4.0 - 0.5 * restitution, 5.0],
                                                       [5.0 + 0.5 * restitution, 5.0]], atol=1e-13)
    assert c["energy_dissipated"] == pytest.approx(1.0 - restitution ** 2, abs=1e-14)
    assert sim.kinetic_energy() == pytest.approx(restitution ** 2, abs=1e-14)


def test_oblique_collision():
    # Closed form: contact time from |dr + dv t| = 1, normal n at contact, tangential
    # components unchanged, normal ones through the paper's matrix; momentum conserved.
    r = 0.7
    p1, p2 = np.array([2.0, 4.0]), np.array([6.0, 4.6])
    v1, v2 = np.array([1.3, 0.2]), np.array([-0.9, -0.1])
    sim = two_disks(r, [p1, p2], [v1, v2])
    dr, dv = p1 - p2, v1 - v2
    b, a, c = dr @ dv, dv @ dv, dr @ dr - 1.0
    t_contact = (-b - math.sqrt(b * b - a * c)) / a
    n = (dr + dv * t_contact)
    n /= np.linalg.norm(n)
    v1n, v2n = v1 @ n, v2 @ n
    m = 0.5 * np.array([[1 - r, 1 + r], [1 + r, 1 - r]])
    v1n_new, v2n_new = m @ [v1n, v2n]
    v1_new = v1 + (v1n_new - v1n) * n
    v2_new = v2 + (v2n_new - v2n) * n
    t_end = t_contact + 0.3  # before either disk reaches a wall
    assert sim.advance(t_end, 10_000) == 0
    assert sim.counters()["collisions"] == 1
    np.testing.assert_allclose(sim.velocities(), [v1_new, v2_new], atol=1e-13)
    np.testing.assert_allclose(sim.positions_at(t_end),
                               [p1 + v1 * t_contact + v1_new * 0.3, p2 + v2 * t_contact + v2_new * 0.3],
                               atol=1e-12)
    np.testing.assert_allclose(sim.velocities().sum(axis=0), v1 + v2, atol=1e-14)
    assert sim.counters()["energy_dissipated"] == pytest.approx(0.25 * (1 - r * r) * (v1n - v2n) ** 2, rel=1e-12)


def test_miss_and_receding_pairs_do_not_collide():
    sim = two_disks(0.5, [[3.0, 3.0], [6.0, 4.2]], [[1.0, 0.0], [-1.0, 0.0]])  # offset 1.2 > 1: miss
    sim.advance(2.5, 10_000)
    sim2 = two_disks(0.5, [[3.0, 5.0], [4.0, 5.0]], [[-0.1, 0.0], [0.1, 0.0]])  # touching, receding
    sim2.advance(1.0, 10_000)
    assert sim.counters()["collisions"] == 0 and sim2.counters()["collisions"] == 0


def test_disk_bouncing_between_walls():
    # One disk along x between the specular walls: its centre moves on a triangle wave
    # between 1/2 and L - 1/2, and every far-wall hit transfers momentum 2|v_x|.
    length, speed = 7.0, 1.7
    sim = Simulation(params_from_scene(tiny_scene(1, length=length)), np.array([[2.0, 5.0]]), np.array([[speed, 0.0]]))
    t_end = 40.0
    sim.advance(t_end, 100_000)
    span = length - 1.0
    s = (2.0 - 0.5 + speed * t_end) % (2 * span)
    x_expected = 0.5 + (s if s <= span else 2 * span - s)
    assert sim.positions_at(t_end)[0, 0] == pytest.approx(x_expected, abs=1e-11)
    hits_far = math.floor((2.0 - 0.5 + speed * t_end - span) / (2 * span)) + 1
    c = sim.counters()
    assert c["far_wall_hits"] == hits_far
    assert c["momentum_far_wall"] == pytest.approx(2 * speed * hits_far, rel=1e-12)
    assert abs(sim.velocities()[0, 0]) == pytest.approx(speed, rel=1e-15)


def emitted_velocities(kind, n_emissions, temperature=1.0, **heated):
    """(incoming |v_x|, emitted v_x, emitted v_y) of n_emissions heated-wall events of one disk."""
    sim = Simulation(params_from_scene(tiny_scene(1, length=2.0, width=2.0, kind=kind, temperature=temperature,
                                                  **heated)),
                     np.array([[1.0, 1.0]]), np.array([[-1.0, 0.3]]))
    out = np.empty((n_emissions, 3))
    k, hits = 0, 0
    t = 0.0
    while k < n_emissions:
        v_before = sim.velocities()[0]
        t += 1e6
        sim.advance(t, 1)  # exactly one event
        c = sim.counters()["heated_wall_hits"]
        if c != hits:
            hits = c
            out[k] = (abs(v_before[0]), *sim.velocities()[0])
            k += 1
        t = sim.time
    return out


def test_thermal_wall_emits_the_flux_maxwellian():
    # v_x: P(v_x) = (v_x/T_w) exp(-v_x^2/2T_w), CDF 1 - exp(-v^2/2T_w); v_y ~ N(0, T_w).
    # Kolmogorov-Smirnov p-values; with the fixed seed they are fixed numbers.  At
    # n = 20000 the threshold 1e-3 rejects a v_x law with T_w off by 5% (p ~ 3e-6) or
    # a wrong shape; the KS test on v_y is weak against a scale error (5% in the
    # variance: p ~ 0.5), which the second moments below catch at the 4% level.
    tw = 2.0
    n = 20_000
    _, vx, vy = emitted_velocities("thermal", n, temperature=tw).T
    assert (vx > 0).all()
    assert stats.kstest(vx, lambda v: 1.0 - np.exp(-v * v / (2 * tw))).pvalue > 1e-3
    assert stats.kstest(vy, stats.norm(scale=math.sqrt(tw)).cdf).pvalue > 1e-3
    # mean emitted energy: <v_x^2>/2 + <v_y^2>/2 = T_w + T_w/2 = 1.5 T_w; 4 standard
    # errors (sigma_E = 1.22 T_w, so 4 sigma / sqrt(n) = 2.3% of the mean)
    energy = 0.5 * (vx ** 2 + vy ** 2)
    assert abs(energy.mean() - 1.5 * tw) < 4 * energy.std(ddof=1) / math.sqrt(n)
    # the two components separately: <v_x^2> = 2 T_w (flux Maxwellian), <v_y^2> = T_w
    for v2, expected in ((vx ** 2, 2 * tw), (vy ** 2, tw)):
        assert abs(v2.mean() - expected) < 4 * v2.std(ddof=1) / math.sqrt(n)


def test_maxwell_wall_accommodation():
    # With probability a the disk is re-emitted thermally, else reflected (|v_x| kept).
    # Reflections are recognised by |v_x| unchanged; binomial error sqrt(a(1-a)/n), 4 sigma.
    a, n = 0.3, 4000
    vin, vx, _ = emitted_velocities("maxwell", n, accommodation=a).T
    specular = np.isclose(vx, vin, rtol=1e-13)
    thermal_fraction = 1.0 - specular.mean()
    assert abs(thermal_fraction - a) < 4 * math.sqrt(a * (1 - a) / n)


def test_specular_heated_wall_reflects():
    vin, vx, vy = emitted_velocities("specular", 50).T
    np.testing.assert_allclose(vx, vin, rtol=1e-14)
    np.testing.assert_allclose(np.abs(vy), 0.3, rtol=1e-14)


def test_totally_inelastic_pair_does_not_recollide_at_zero_time():
    # r = 0: after the collision the pair moves together with zero normal relative
    # velocity (b ~ 1e-16 from round-off); the approach tolerance keeps it from
    # re-colliding at zero time.  Path: collide at t = 2/1.5, drift at 0.25 to the far
    # wall, disk 2 bounces, meets disk 1 again (r = 0: both stop).  Exactly 2 collisions.
    sim = two_disks(0.0, [[2.0, 5.0], [4.0, 5.0]], [[1.0, 0.0], [-0.5, 0.0]])
    from reference_sim import core

    assert sim.advance(200.0, 100_000) == core.DONE
    c = sim.counters()
    assert c["collisions"] == 2 and c["far_wall_hits"] == 1
    np.testing.assert_allclose(sim.velocities(), 0.0, atol=1e-15)
    assert c["events"] < 100


def test_overlapping_pair_from_round_off():
    # A pair found overlapping (here by 1e-9) collides at once if it approaches, and
    # is left to separate if it does not.
    approaching = two_disks(1.0, [[4.0, 5.0], [5.0 - 1e-9, 5.0]], [[0.1, 0.0], [-0.1, 0.0]])
    approaching.advance(1.0, 1000)
    assert approaching.counters()["collisions"] == 1
    np.testing.assert_allclose(approaching.velocities(), [[-0.1, 0.0], [0.1, 0.0]], atol=1e-15)
    receding = two_disks(1.0, [[4.0, 5.0], [5.0 - 1e-9, 5.0]], [[-0.1, 0.0], [0.1, 0.0]])
    receding.advance(1.0, 1000)
    assert receding.counters()["collisions"] == 0
    assert np.diff(receding.positions_at(1.0)[:, 0])[0] == pytest.approx(1.2 - 1e-9, abs=1e-12)


def test_free_flights_between_walls_and_disks():
    # A flight runs from one collision of a disk (with a disk or a wall) to its next:
    # a disk bouncing along x between the walls flies L - 1 between hits, starting at
    # x = 1/2 or L - 1/2; the open flight from t = 0 (no collision yet) is not counted.
    length, speed = 7.0, 1.7
    scene = scene_from_dict({
        "name": "flights",
        "system": {"n_particles": 1, "length": length, "width": 10.0, "restitution": 1.0},
        "heated_wall": {"kind": "specular"},
        "run": {"equilibration_time": 0.0, "sampling_time": 10.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": True},
    })
    sim = Simulation(params_from_scene(scene), np.array([[2.0, 5.0]]), np.array([[speed, 0.0]]))
    sim.advance(30.0, 10_000)
    start_x, lengths, end_t = sim.take_flights()
    hits = sim.counters()["far_wall_hits"] + sim.counters()["heated_wall_hits"]
    assert len(lengths) == hits - 1
    np.testing.assert_allclose(lengths, length - 1.0, rtol=1e-13)
    np.testing.assert_allclose(np.sort(np.unique(np.round(start_x, 9))), [0.5, length - 0.5])
    np.testing.assert_allclose(np.diff(end_t), (length - 1.0) / speed, rtol=1e-12)
    # two disks: the head-on collision at t = 1 ends both flights opened at their wall hits
    scene2 = scene.replace(system=dataclasses.replace(scene.system, n_particles=2, length=10.0))
    sim2 = Simulation(params_from_scene(scene2), np.array([[3.0, 5.0], [6.0, 5.0]]), np.array([[-1.0, 0.0], [1.0, 0.0]]))
    sim2.advance(8.0, 10_000)
    start_x, lengths, end_t = sim2.take_flights()
    # walls at t = 2.5 (x = 0.5) and t = 3.5 (x = 9.5), then they meet at x = 5 and 6 at t = 7
    np.testing.assert_allclose(end_t, [7.0, 7.0], atol=1e-12)
    order = np.argsort(start_x)
    np.testing.assert_allclose(start_x[order], [0.5, 9.5], atol=1e-12)
    np.testing.assert_allclose(lengths[order], [4.5, 3.5], atol=1e-12)
