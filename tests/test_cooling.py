"""Free cooling of inelastic disks: Haff's law and its kinetic-theory constants, both engines.

A gas of inelastic disks in a box with elastic walls cools, and while it stays
homogeneous its temperature follows Haff's law (P. K. Haff, J. Fluid Mech. 134,
401 (1983)),

    T(t) = T0 / (1 + t / tau)^2,    1 / tau = zeta(T0) / 2,

with the cooling rate zeta = -d ln T / dt of Enskog's kinetic theory.  In two
dimensions (d = m = 1, T = <v^2>/2, velocity variance T per component), for a
Maxwellian gas:

* collisions per disk per unit time  w = n chi sqrt(pi T): the relative speed has
  mean sqrt(pi T), the collision cross-section of two disks is 2 d, and each
  collision involves two disks;
* energy lost per collision (1 - r^2) <g_n^2> / 4 = (1 - r^2) T: the normal
  relative velocity of colliding pairs, weighted by the rate |g_n|, has
  <g_n^2> = 4 T;
* so zeta = (1 - r^2) w.

chi is the contact value of the pair correlation of hard disks, from Henderson's
equation of state, chi = (1 - 7 phi / 16) / (1 - phi)^2 (D. Henderson, Mol. Phys.
30, 971 (1975)).  Two corrections of known size are made:

* the homogeneous cooling state is not Maxwellian: its fourth cumulant
  a2 = 16 (1 - r)(1 - 2 r^2) / (57 - 25 r + 30 r^2 (1 - r)) (T. P. C. van Noije and
  M. H. Ernst, Granular Matter 1, 57 (1998), d = 2; -0.027 at r = 0.9) changes the
  collision rate by (1 - a2/16) and the loss per collision by
  (1 + 3 a2/16) / (1 - a2/16) (both checked in developing this test by a Monte
  Carlo integration over the Sonine-corrected distribution, 2 10^7 pairs: -0.0615
  and +0.193 per unit a2 for the rate and the energy loss rate, against -1/16 and
  3/16);
* walls: a disk whose centre is within 1 d of the line its centre cannot cross
  finds partners on the open side only; for isotropic velocities its rate is
  1 - arccos(h)/pi of the bulk rate at distance h from that line, on average
  1 - 1/pi over the layer, so the rate of the
  whole box is lower by (1/pi) x (the layer's share of the area the centres can
  reach).  The density n is N over that area, (L - 1)(W - 1).

The exact engine is checked against these closed forms in a dilute box (area
fraction 0.01, where chi = 1.016 and the homogeneous state is stable: with
the shear viscosity of dilute disks, eta = sqrt(T / pi) / 2, the shear mode
between elastic walls grows only in boxes wider than
pi / (n sqrt(pi (1 - r^2))) = 310 d; this box is 125 d).  The
LAMMPS engine is checked against the exact engine in a dense box (area fraction
0.2), where the closed forms hold less well (the walls raise the density next to
them, and the box is wider than its shear-instability length, 16 d, so shear
modes grow by a factor ~2 over the run), with the same scene and seeds on both
engines: the same physics, whatever it is.  Last, the sign and size of the cooling
state's a2 itself, in the dilute box.
"""

import math

import numpy as np
import pytest

from granlmp.placement import initial_state
from granlmp.scene import scene_from_dict
from reference_sim import core
from granlmp.reference import params_from_scene
from reference_sim.simulation import Simulation


def cooling_scene(n, side, restitution, seed, sampling_time=10.0, mean_free_path=False):
    return scene_from_dict({
        "name": "cooling",
        "system": {"n_particles": n, "length": side, "width": side, "restitution": restitution,
                   "initial_temperature": 1.0},
        "heated_wall": {"kind": "specular"},
        "run": {"seed": seed, "equilibration_time": 0.0, "sampling_time": sampling_time,
                "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": mean_free_path, "velocity_histograms": False, "bins": 4},
    })


def henderson_chi(phi):
    return (1.0 - 7.0 * phi / 16.0) / (1.0 - phi) ** 2


def hcs_a2(r):
    """Fourth cumulant of the homogeneous cooling state of disks (van Noije & Ernst 1998, d = 2)."""
    return 16.0 * (1.0 - r) * (1.0 - 2.0 * r * r) / (57.0 - 25.0 * r + 30.0 * r * r * (1.0 - r))


def wall_factor(length, width):
    """Collision rate of the box over the bulk rate: 1 - (1/pi) x (share of the 1-d wall layer)."""
    area = (length - 1.0) * (width - 1.0)
    layer = area - (length - 3.0) * (width - 3.0)
    return 1.0 - layer / area / math.pi


def test_wall_factor_and_a2_values():
    # the corrections used below, at the test's parameters
    assert wall_factor(125.0, 125.0) == pytest.approx(1.0 - 492.0 / 15376.0 / math.pi)
    assert hcs_a2(1.0) == 0.0 and hcs_a2(1.0 / math.sqrt(2.0)) == pytest.approx(0.0, abs=1e-15)
    assert hcs_a2(0.9) == pytest.approx(-0.0269, abs=1e-4)


def test_reference_engine_free_cooling_follows_haff_and_enskog():
    n, side, r, seeds = 200, 125.0, 0.9, 64
    density = n / (side - 1.0) ** 2
    chi = henderson_chi(density * math.pi / 4.0)
    a2 = hcs_a2(r)
    rate_coeff = density * chi * math.sqrt(math.pi) * (1.0 - a2 / 16.0) * wall_factor(side, side)
    loss_coeff = (1.0 - r * r) * (1.0 + 3.0 * a2 / 16.0) / (1.0 - a2 / 16.0)
    rate_ratio, loss_ratio, haff_dev = [], [], []
    for seed in range(1, seeds + 1):
        scene = cooling_scene(n, side, r, seed)
        sim = Simulation(params_from_scene(scene), *initial_state(scene))
        t0_temp = sim.kinetic_energy() / n
        tau = 2.0 / (loss_coeff * rate_coeff * math.sqrt(t0_temp))
        steps = 40  # to t = 2 tau
        collisions = expected = lost = weighted = 0.0
        temp, before = t0_temp, sim.counters()
        for k in range(1, steps + 1):
            assert sim.advance(k * 2.0 * tau / steps, 10 ** 12) == core.DONE
            new_temp = sim.kinetic_energy() / n
            c = sim.counters()
            dc = c["collisions"] - before["collisions"]
            collisions += dc
            # expected collisions: the trapezoid rule for N w(T) over the interval
            expected += n * rate_coeff * 0.5 * (math.sqrt(temp) + math.sqrt(new_temp)) * 2.0 * tau / steps
            lost += c["energy_dissipated"] - before["energy_dissipated"]
            weighted += dc * (new_temp - temp) / math.log(new_temp / temp)  # T at the collisions, log-mean
            temp, before = new_temp, c
        rate_ratio.append(collisions / expected)
        loss_ratio.append(lost / weighted / loss_coeff)
        haff_dev.append(math.log(temp / t0_temp) + 2.0 * math.log(3.0))  # ln(T / T_Haff) at t = 2 tau
    # seed-to-seed standard errors of the 64-seed means, measured: 0.0024, 0.0032 and 0.0054
    assert np.mean(rate_ratio) == pytest.approx(1.0, abs=3 * 0.0024)
    assert np.mean(loss_ratio) == pytest.approx(1.0, abs=3 * 0.0032)
    assert np.mean(haff_dev) == pytest.approx(0.0, abs=3 * 0.0054)
    # the corrections matter at this precision: without the wall layer the rate would be 1% off
    assert abs(np.mean(rate_ratio) * wall_factor(side, side) - 1.0) > 0.005


def _cooling_run(engine, out, n, side, r, seed, sampling_time):
    """ln(T_end / T_0), the energy lost per collision over (1 - r^2) T, and collisions per disk."""
    from granlmp.rundir import RunDir

    engine.run_scene(cooling_scene(n, side, r, seed, sampling_time, mean_free_path=True), out, quiet=True)
    ts = RunDir(out).read_timeseries()
    temp, coll, lost = ts["temperature"], ts["collisions"], ts["energy_dissipated"]
    t_mean = np.diff(temp) / np.diff(np.log(temp))  # log-mean T of each interval
    loss = np.diff(lost).sum() / (np.diff(coll) * t_mean).sum() / (1.0 - r * r)
    return math.log(temp[-1] / temp[0]), loss, coll[-1] / n


def test_lammps_free_cooling_matches_the_exact_engine(tmp_path):
    # area fraction 0.2, r = 0.9, from T = 1 to about 0.13 in 30 time units: about 11 collisions
    # per disk; the same scenes and seeds (so the same initial states) on both engines
    from granlmp.lammps import launch as lammps_engine
    from granlmp.reference import engine as reference_engine

    n, side, r, t_end, seeds = 400, 40.0, 0.9, 30.0, 8
    rows = {}
    for name, engine in (("reference", reference_engine), ("lammps", lammps_engine)):
        rows[name] = np.array([_cooling_run(engine, tmp_path / f"{name}{s}", n, side, r, s, t_end)
                               for s in range(1, seeds + 1)])
    ref, lmp = rows["reference"], rows["lammps"]
    # seed-to-seed standard deviations of one run, measured over 16 seeds per engine:
    # ln T 0.046 (reference) and 0.057 (LAMMPS), loss 0.022 and 0.027, collisions 0.24 and 0.30
    sd = np.hypot([0.046, 0.022, 0.24], [0.057, 0.027, 0.30]) / math.sqrt(seeds)
    diff = lmp.mean(axis=0) - ref.mean(axis=0)
    assert np.all(np.abs(diff) < 3 * sd), (diff, sd)
    # and both cool as an inelastic gas must: the energy lost per collision is (1 - r^2) T to
    # within the homogeneous-cooling correction (0.993) and the spread of one dense box
    for eng in (ref, lmp):
        assert eng[:, 1].mean() == pytest.approx(0.993, abs=0.03)


@pytest.mark.slow  # a long physics check (the default run stays under 10 minutes)
def test_cooling_state_fourth_cumulant_changes_sign_at_r_one_over_sqrt2():
    # The velocity distribution of the homogeneous cooling state is not Maxwellian: its
    # fourth cumulant a2 = <v^4> / (2 <v^2>^2) - 1 (d = 2) is negative for r > 1/sqrt(2) and
    # positive below, -0.027 at r = 0.9 and +0.083 at r = 0.5 in the first Sonine
    # approximation (van Noije & Ernst 1998).  That approximation is known to underestimate
    # |a2| at strong dissipation (A. Santos and J. M. Montanero, Granular Matter 11, 157
    # (2009), disks and spheres against simulation).  Measured here over 64 seeds, from 10 to
    # 60 collisions per disk in the dilute box of the Haff test: -0.0290 +- 0.0015 and
    # +0.0968 +- 0.0022, 8% and 17% above it; asserted: the signs and 25%.
    n, side = 200, 125.0
    for r in (0.9, 0.5):
        per_seed = []
        for seed in range(1, 65):
            scene = cooling_scene(n, side, r, seed)
            sim = Simulation(params_from_scene(scene), *initial_state(scene))
            values = []
            for k in range(1, 61):  # a snapshot after every n collisions
                while sim.counters()["collisions"] < k * n:
                    assert sim.advance(math.inf, 200) in (core.MAX_EVENTS, core.DONE)
                if k > 10:  # the cooling state is reached within a few collisions per disk
                    v2 = (sim.velocities() ** 2).sum(axis=1)
                    values.append(0.5 * np.mean(v2 ** 2) / np.mean(v2) ** 2 - 1.0)
            # + 1/n: the ratio of sample moments of n disks is low by 1/n (delta method for a
            # Maxwellian: E[m2 / m1^2] = (<v^4> / <v^2>^2)(1 - 1/n))
            per_seed.append(np.mean(values) + 1.0 / n)
        a2 = np.mean(per_seed)
        assert np.sign(a2) == np.sign(hcs_a2(r))
        assert a2 / hcs_a2(r) == pytest.approx(1.0, abs=0.25), (r, a2, hcs_a2(r))
