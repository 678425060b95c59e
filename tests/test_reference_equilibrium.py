"""reference_sim, tier 4: elastic disks at a thermal wall relax to equilibrium.

At r = 1 the thermal wall (T_w = 1) brings the gas to equilibrium: T = 1 and
uniform density, and the pressure on the elastic walls is the bulk pressure of
the hard-disk fluid.  External reference: the equation of state of
D. Henderson, Mol. Phys. 30, 971 (1975),

    Z = P / (rho T) = (1 + phi^2 / 8) / (1 - phi)^2,

accurate to a few 0.1% against simulations of hard disks below phi = 0.5.  Here
the ideal-gas pressure is rho <v_x^2> = rho T with T = <v^2>/2 (2D, m = k_B = 1).

The wall pressure compared is the one on the middle half of each elastic wall
(summary keys ``pressure_far_wall_mid``, ``pressure_side_walls_mid``): there a
flat wall carries the bulk normal stress exactly, while the whole-wall average
is lower by terms of order d/W from the layers next to the perpendicular walls
(measured: 1-2% at W = 40).  The bulk density is counted in the box less a
layer of MARGIN = 3 d at the walls, where the density oscillates: a large region,
because the density of a small central one fluctuates on the diffusion time of
the box (~L^2 / D, thousands of time units), longer than the run.
"""

import math

import numpy as np
import pytest

import granlmp.reference
from granlmp.placement import initial_state
from granlmp.scene import scene_from_dict
from reference_sim import core
from granlmp.reference import params_from_scene
from reference_sim.simulation import Simulation


MARGIN = 3.0


def henderson_z(area_fraction):
    """Compressibility factor of hard disks, Henderson (1975)."""
    return (1.0 + area_fraction ** 2 / 8.0) / (1.0 - area_fraction) ** 2


def elastic_scene(area_fraction, side, seed=5, **run):
    n = int(round(area_fraction * side * side * 4 / math.pi))
    return scene_from_dict({
        "name": "equilibrium",
        "system": {"n_particles": n, "length": side, "width": side, "restitution": 1.0},
        "heated_wall": {"kind": "thermal", "temperature": 1.0},
        "run": {"seed": seed, **run},
        "measure": {"mean_free_path": False, "velocity_histograms": False, "bins": 10},
    })


@pytest.mark.parametrize("area_fraction,sampling_time", [(0.2, 4000.0), (0.4, 2000.0)])
def test_wall_pressure_matches_henderson_eos(area_fraction, sampling_time):
    side = 40.0
    scene = elastic_scene(area_fraction, side, equilibration_time=100.0, sampling_time=sampling_time,
                          blocks=20)
    sim = Simulation(params_from_scene(scene), *initial_state(scene))
    sim.advance(100.0, 10 ** 12)
    n_blocks, block = 20, sampling_time / 20
    z_blocks, t_blocks, rho_blocks = [], [], []
    before = sim.counters()
    t = 100.0
    for _ in range(n_blocks):
        rho, temp = [], []
        for _ in range(int(block)):
            t += 1.0
            assert sim.advance(t, 10 ** 12) == core.DONE
            p = sim.positions_at(t)
            inside = (np.abs(p[:, 0] - side / 2) < side / 2 - MARGIN) & \
                (np.abs(p[:, 1] - side / 2) < side / 2 - MARGIN)
            rho.append(inside.sum() / (side - 2 * MARGIN) ** 2)
            temp.append(sim.kinetic_energy() / scene.system.n_particles)
        c = sim.counters()
        momentum = (c["momentum_far_wall_mid"] - before["momentum_far_wall_mid"]
                    + c["momentum_side_walls_mid"] - before["momentum_side_walls_mid"])
        pressure = momentum / ((0.5 * side + side) * block)  # middle halves: W/2 + 2 (L/2)
        before = c
        z_blocks.append(pressure / (np.mean(rho) * np.mean(temp)))
        t_blocks.append(np.mean(temp))
        rho_blocks.append(np.mean(rho))
    z_blocks = np.array(z_blocks)
    z, z_err = z_blocks.mean(), z_blocks.std(ddof=1) / math.sqrt(n_blocks)
    phi_bulk = np.mean(rho_blocks) * math.pi / 4
    expected = henderson_z(phi_bulk)
    # 4 block standard errors (blocks of 100-200 time units, longer than the
    # relaxation time of the pressure) plus 0.5% for the EOS itself
    assert abs(z - expected) < 4 * z_err + 0.005 * expected, (z, z_err, expected)
    # the thermal wall sets T = T_w = 1: the total energy relaxes through the wall over
    # ~N / (wall hits per time) ~ 100 time units, so blocks are nearly independent
    t_blocks = np.array(t_blocks)
    assert abs(t_blocks.mean() - 1.0) < 4 * t_blocks.std(ddof=1) / math.sqrt(n_blocks)


def test_equilibrium_profiles_are_flat(tmp_path):
    # the run directory's profiles: T = 1 and the density uniform in x, within 4 standard
    # errors per bin (block errors of the sampler), except the two bins at the x walls,
    # which hold the wall layering
    scene = elastic_scene(0.2, 40.0, equilibration_time=100.0, sampling_time=3000.0, blocks=20)
    granlmp.reference.run_scene(scene, tmp_path, quiet=True)
    prof = granlmp.reference.engine.RunDir(tmp_path).read_profiles()
    inner = slice(1, -1)
    density = prof["density_ratio"][inner]
    density_err = prof["density_ratio_err"][inner]
    mean_density = np.average(density, weights=1 / density_err ** 2)
    assert (np.abs(density - mean_density) < 4 * density_err).all()
    temperature, temperature_err = prof["temperature"][inner], prof["temperature_err"][inner]
    assert (np.abs(temperature - 1.0) < 4 * temperature_err).all()
    # and no drift: <v_x> = 0
    assert (np.abs(prof["drift_x"][inner]) < 4 * prof["drift_x_err"][inner]).all()


def test_run_errors_of_z_and_wall_pressure_match_the_scatter_over_seeds(tmp_path):
    # The summary's Z = P_far,mid / (rho T) and its blocking error (granlmp.analysis.stats.correlated), over
    # 16 independent runs of a small box (115 disks, area fraction 0.1, whose kinetic
    # energy wanders over ~100 time units): the runs' scatter must be what their error bars
    # say.  The standard deviation of 16 values scatters by 1/sqrt(30) = 18%, so the ratio
    # of the scatter to the mean error bar must lie within [0.55, 1.5] (measured: 0.92).
    zs, z_errs, converged, phis = [], [], [], []
    for seed in range(1, 17):
        scene = elastic_scene(0.1, 30.0, seed=seed, equilibration_time=50.0, sampling_time=1600.0,
                              blocks=10)
        s = granlmp.reference.run_scene(scene, tmp_path / str(seed), quiet=True)
        zs.append(s["compressibility_far_wall_mid"])
        phis.append(s["bulk_density"] * math.pi / 4)
        z_errs.append(s["compressibility_far_wall_mid_err"])
        converged.append(s["compressibility_error_converged"])
        assert s["pressure_far_wall_mid_err"] > 0 and s["bulk_temperature_err"] > 0
    assert all(converged)
    ratio = np.std(zs, ddof=1) / np.mean(z_errs)
    assert 0.55 < ratio < 1.5, ratio
    # and Z itself is Henderson's at the bulk density (the mean of 16 runs, to 3 of its errors;
    # measured 1.2498 +- 0.0045 against 1.2537)
    assert np.mean(zs) == pytest.approx(henderson_z(np.mean(phis)), abs=3 * np.std(zs, ddof=1) / 4)
