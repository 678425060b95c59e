"""The LAMMPS engine's collisional P_xx(x): compute stress/cartesian as heated_box.in sets it up.

Closed form: summed over the bins, the line-contour P_xx times the bin area is the
total pair virial sum_contacts dx f_x, which compute stress/atom gives exactly (from
the forces LAMMPS applied).  compute stress/cartesian re-evaluates each contact force
with the pair style's single(), which takes the velocities at the end of the step
while the applied force used the half-step velocities; the damping term therefore
differs by O(damping x dt), zero at r = 1.  The engine therefore scales each interval's
line-contour profile to the exact total (granlmp.lammps.events.scale_to_total), keeping only its
shape.
"""

import numpy as np
import pytest

from granlmp.lammps.events import scale_to_total
from granlmp.lammps.inputs import INPUT_FILE, command_line, input_variables, write_data_file
from granlmp.lammps.loader import load_lammps
from granlmp.scene import scene_from_dict


def stress_totals(tmp_path, restitution, length=10.3, width=12.0, bins=60, samples=40):
    """(rows of the compute, [(sum of its P_xx x bin area, exact pair virial)] over ``samples`` steps).

    Each sample is taken at the end of a step, as fix ave/time samples it in a run.  A
    dense gas (area fraction 0.6), so that contacts are open at most sampled steps.
    L = 10.3 with 60 bins is a case where int(L / (L / 60)) is 59 in floating point.
    """
    from lammps.constants import LMP_SIZE_ROWS, LMP_STYLE_GLOBAL, LMP_TYPE_ARRAY, LMP_TYPE_SCALAR

    n = int(0.6 * length * width / (np.pi / 4))
    scene = scene_from_dict({"name": "stress", "system": {"n_particles": n, "length": length, "width": width,
                                                          "restitution": restitution},
                             "run": {"seed": 5, "equilibration_time": 0.0, "sampling_time": 2.0, "blocks": 2},
                             "measure": {"bins": bins}})
    write_data_file(tmp_path / "initial.data", scene)
    variables = input_variables(scene, str(tmp_path / "s"), start="data", data=str(tmp_path / "initial.data"))
    lammps = load_lammps()
    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"] + command_line(variables))
    out = []
    try:
        lmp.file(str(INPUT_FILE))
        lmp.command("compute st_atom all stress/atom NULL pair")
        lmp.command("compute st_total all reduce sum c_st_atom[1]")
        for _ in range(samples):
            lmp.command("run 61 post no")
            rows = lmp.extract_compute("sc", LMP_STYLE_GLOBAL, LMP_SIZE_ROWS)
            arr = lmp.extract_compute("sc", LMP_STYLE_GLOBAL, LMP_TYPE_ARRAY)
            pxx = np.array([arr[i][5] for i in range(rows)])
            exact = -lmp.extract_compute("st_total", LMP_STYLE_GLOBAL, LMP_TYPE_SCALAR)
            out.append((pxx.sum() * (length / bins) * width, exact))
    finally:
        lmp.close()
    return rows, np.array(out)


def test_line_contour_sums_to_the_exact_pair_virial_at_r_1(tmp_path):
    rows, totals = stress_totals(tmp_path, 1.0)
    assert rows == 60  # the bin width asked for, L/(bins + 1/2), gives exactly the scene's bins
    assert (totals[:, 1] > 0).mean() > 0.5  # contacts were open at most sampled steps
    np.testing.assert_allclose(totals[:, 0], totals[:, 1], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("restitution, bound", [(0.9, 0.015), (0.5, 0.08)])
def test_line_contour_misses_part_of_the_damping(tmp_path, restitution, bound):
    """Measured on this gas at the default 15 steps per contact: the line contour's total is
    0.68% short at r = 0.9 and 4.0% at r = 0.5 (docs/lammps_engine.md); the bounds are twice
    that.  It is why the engine rescales the profile to the exact total."""
    _, totals = stress_totals(tmp_path, restitution)
    rel = totals[:, 0].sum() / totals[:, 1].sum() - 1.0  # over all sampled contacts
    assert abs(rel) < bound, rel
    assert rel < -1e-4  # short: the damping is evaluated at other velocities


def test_scale_to_total_keeps_the_shape():
    pxx = np.array([0.0, 1.0, 3.0])
    out = scale_to_total(pxx, 2.0, 16.0)
    np.testing.assert_allclose(out, [0.0, 2.0, 6.0])  # sum x area = 16, ratios kept
    np.testing.assert_array_equal(scale_to_total(np.zeros(3), 2.0, 0.0), np.zeros(3))
    cancelling = np.array([1.0, -1.0, 1e-6])  # sums to ~0: left as it is
    np.testing.assert_array_equal(scale_to_total(cancelling, 2.0, 5.0), cancelling)
