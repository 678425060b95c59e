"""docs/opening_runs.md's MDAnalysis and pandas recipes on a real short run of the exact engine."""

import json
import math

import numpy as np
import pandas
import pytest

import granlmp
from granlmp.analysis.measure.frames import frames_from_lammps_dump, scan_lammps_dump
from granlmp.scene import scene_from_dict

#: MDAnalysis's float32 against the run's float64 [relative]
FLOAT32 = 1e-6


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """20 disks, window t = 2 to 8, a frame every time unit: about a second."""
    scene = scene_from_dict({"name": "open", "system": {"n_particles": 20, "length": 10.0, "width": 5.0,
                                                        "restitution": 0.9},
                             "run": {"equilibration_time": 2.0, "sampling_time": 6.0, "blocks": 3},
                             "measure": {"bins": 5, "trajectory_interval": 1.0}})
    return granlmp.run(scene, engine="reference", out=tmp_path_factory.mktemp("open") / "run")


@pytest.mark.filterwarnings("ignore:Guessed all Masses")
def test_mdanalysis_recipe(run):
    """The doc's Universe: 20 atoms, 9 frames at t = 0..8, x and y as the project's reader gives them,
    z shifted to 0.5 by the box corner, and T = <v^2>/2 of each frame equal to timeseries.csv's."""
    import MDAnalysis

    summary = json.loads((run.path / "summary.json").read_text())
    dt = summary.get("trajectory_time_unit") or summary["timestep"]
    dump = run.path / "trajectory.lammpstrj"
    u = MDAnalysis.Universe(str(dump), format="LAMMPSDUMP", dt=dt)
    assert len(u.atoms) == 20 and len(u.trajectory) == 9
    ours = list(frames_from_lammps_dump(dump, 10.0, 5.0, dt, n_frames=len(scan_lammps_dump(dump).steps)))
    series = run.timeseries.set_index("time")["temperature"]
    order = np.argsort(u.atoms.ids)
    for ts, frame in zip(u.trajectory, ours):
        assert ts.time == pytest.approx(frame.time, abs=1e-9)
        np.testing.assert_allclose(u.atoms.positions[order, :2], frame.positions, rtol=FLOAT32)
        np.testing.assert_allclose(u.atoms.positions[:, 2], 0.5)
        temperature = float((u.atoms.velocities[:, :2].astype(float) ** 2).sum(axis=1).mean() / 2)
        assert temperature == pytest.approx(series[round(ts.time)], rel=FLOAT32)


def test_pandas_recipe(run):
    """open_run(DIR).profiles is pandas.read_csv of profiles.csv; summed over the bins, the area
    fraction times the bin's area is N pi / 4 (the paper's normalisation, eq. bcnorm)."""
    profiles = granlmp.open_run(run.path).profiles
    direct = pandas.read_csv(run.path / "profiles.csv")
    pandas.testing.assert_frame_equal(profiles, direct, check_dtype=False)
    assert {"x", "density_ratio", "density_ratio_err", "temperature_err"} <= set(profiles.columns)
    bin_width = 10.0 / len(profiles)
    assert (profiles["area_fraction"] * bin_width * 5.0).sum() == pytest.approx(20 * math.pi / 4, rel=1e-12)
    assert len(granlmp.open_run(run.path).timeseries) == 9
    with np.load(run.path / "velocity_hist.npz", allow_pickle=False) as hist:
        assert hist["p_vx"].shape == (len(hist["centres"]), len(hist["v_edges"]) - 1)
