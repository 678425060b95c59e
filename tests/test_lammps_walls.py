"""The heated wall in LAMMPS: emitted velocities, the maxwell wall's accommodation, exact wall tallies."""

import math

import numpy as np
import pytest
from scipy import stats

from granlmp.lammps.contact import time_step
from granlmp.lammps.driver import run_interval
from granlmp.lammps.events import FlightTracker, read_events, wall_tally
from granlmp.lammps.inputs import INPUT_FILE, command_line, input_variables, write_data_file
from granlmp.lammps.loader import load_lammps
from granlmp.scene import scene_from_dict


def narrow_scene(kind="thermal", accommodation=0.5):
    """A dilute strip 3 d long: disks cross it in ~2 time units, so the heated wall is hit often."""
    return scene_from_dict({"name": "strip", "system": {"n_particles": 100, "length": 3.0, "width": 400.0,
                                                        "restitution": 0.95},
                            "heated_wall": {"kind": kind, "accommodation": accommodation},
                            "run": {"seed": 11, "equilibration_time": 0.0, "sampling_time": 60.0,
                                    "blocks": 2}})


def wall_events(scene, tmp_path, intervals):
    """Rows of the walls event dump over ``intervals`` sample intervals (the engine's way)."""
    lammps = load_lammps()
    write_data_file(tmp_path / "initial.data", scene)
    variables = input_variables(scene, str(tmp_path / "w"), start="data", data=str(tmp_path / "initial.data"))
    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"] + command_line(variables))
    rows = []
    try:
        lmp.file(str(INPUT_FILE))
        for k in range(intervals):
            run_interval(lmp, time_step(scene).steps_per_sample, reopen=k > 0)
            lmp.command("set group all z 0.0")
            rows.append(read_events(tmp_path / "w.walls.events", 11)[1])
    finally:
        lmp.close()
    return np.concatenate(rows)


def half_velocities(rows, scene):
    h = 0.5 * time_step(scene).dt
    a = rows[:, 7:9] + rows[:, 9:11] * h
    b = rows[:, 3:5] - rows[:, 5:7] * h
    return a, b


def test_thermal_wall_emits_flux_maxwellian(tmp_path):
    """Emitted v_x has P(v_x) = v_x exp(-v_x^2/2) (Rayleigh), v_y is Gaussian of variance 1.

    ~1100 emissions; Kolmogorov-Smirnov against the exact distributions with
    p > 1e-3 (seeded run, so deterministic; at the 1e-3 level a correct wall
    fails one seed in a thousand), and the moments within 4 standard errors.
    """
    scene = narrow_scene()
    rows = wall_events(scene, tmp_path, 50)
    a, b = half_velocities(rows, scene)
    heated = (rows[:, 1] < 1.5) & (np.abs(b[:, 0] - a[:, 0]) > 1e-9)
    vx, vy = b[heated, 0], b[heated, 1]
    assert len(vx) > 800
    assert np.all(vx > 0)
    assert stats.kstest(vx, stats.rayleigh.cdf).pvalue > 1e-3
    assert stats.kstest(vy, stats.norm.cdf).pvalue > 1e-3
    n = len(vx)
    assert abs(np.mean(vx ** 2) - 2.0) < 4 * np.std(vx ** 2) / math.sqrt(n)
    assert abs(np.mean(vy ** 2) - 1.0) < 4 * np.std(vy ** 2) / math.sqrt(n)


def test_maxwell_wall_accommodation(tmp_path):
    """maxwell wall: a fraction `accommodation` of hits is re-emitted thermally (v_y redrawn), the rest specular.

    A specular hit keeps v_y exactly; the fraction with v_y changed must match
    0.3 within 4 binomial standard errors.
    """
    scene = narrow_scene("maxwell", 0.3)
    rows = wall_events(scene, tmp_path, 30)
    a, b = half_velocities(rows, scene)
    heated = (rows[:, 1] < 1.5) & (np.abs(b[:, 0] - a[:, 0]) > 1e-9)
    redrawn = np.abs(b[heated, 1] - a[heated, 1]) > 1e-9
    n = heated.sum()
    assert n > 500
    assert abs(redrawn.mean() - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    specular = ~redrawn
    np.testing.assert_allclose(b[heated][specular, 0], -a[heated][specular, 0], rtol=1e-12)


def test_wall_tally_arithmetic():
    """wall_tally on hand-made rows: a far-wall bounce, a side bounce, a heated emission, a corner."""
    h = 0.0
    rows = np.array([
        # id  x     y     vx    vy    fx fy  pvx   pvy   pfx pfy
        [1, 9.5, 3.0, -2.0, 0.5, 0, 0, 2.0, 0.5, 0, 0],    # far wall: impulse 4
        [2, 4.0, 0.5, 1.0, 3.0, 0, 0, 1.0, -3.0, 0, 0],    # side wall: impulse 6
        [3, 0.5, 3.0, 1.5, 0.2, 0, 0, -1.0, 0.7, 0, 0],    # heated: energy 0.5*(2.25+0.04-1-0.49)
        [4, 0.5, 0.5, 1.0, 1.0, 0, 0, -1.0, -2.0, 0, 0],   # heated corner: y change not a side hit
    ])
    tally = wall_tally(rows, h, 10.0)
    assert tally.impulse_far == pytest.approx(4.0)
    assert tally.impulse_side == pytest.approx(6.0)
    assert tally.heated_hits == 2
    assert tally.energy_injected == pytest.approx(0.5 * (2.25 + 0.04 - 1 - 0.49) + 0.5 * (2 - 5))


def test_flight_tracker_definition():
    """Flights run between consecutive events of a disk, across calls; starts are the earlier event."""
    tr = FlightTracker(2)
    sx, ln = tr.update(np.array([5, 9, 7]), np.array([1, 1, 2]), np.array([[1.0, 1.0], [4.0, 5.0], [2.0, 2.0]]))
    np.testing.assert_allclose(sx, [1.0])
    np.testing.assert_allclose(ln, [5.0])
    sx, ln = tr.update(np.array([12, 12]), np.array([2, 2]), np.array([[2.0, 5.0], [2.0, 5.0]]))
    np.testing.assert_allclose(sx, [2.0])  # duplicate event in one step counts once
    np.testing.assert_allclose(ln, [3.0])
