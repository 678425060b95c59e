"""MDAnalysis reads the engine's dump; granlmp analyse reproduces the engine's on-the-fly profiles."""

import numpy as np

from granlmp.analysis.measure.frames import frames_from_lammps_dump
from granlmp.lammps.analyse import analyse_dump, main
from granlmp.lammps import run_scene, time_step
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict


def test_dump_frames_undo_mdanalysis_shift(tmp_path):
    """A dump with a box lower corner of (-2, 3): positions come back in the dump's coordinates."""
    dump = tmp_path / "d.lammpstrj"
    dump.write_text("ITEM: TIMESTEP\n10\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff pp\n"
                    "-2 10\n3 13\n-0.5 0.5\nITEM: ATOMS id type x y z vx vy vz\n"
                    "2 1 6.0 7.75 0 1.5 -0.25 0\n1 1 4.25 5.5 0 0.5 -0.25 0\n")
    (frame,) = frames_from_lammps_dump(dump, 12.0, 10.0, timestep=0.01, origin=(-2.0, 3.0))
    assert frame.time == 0.1
    np.testing.assert_allclose(frame.positions, [[6.25, 2.5], [8.0, 4.75]], rtol=1e-6)
    np.testing.assert_allclose(frame.velocities, [[0.5, -0.25], [1.5, -0.25]])


def test_analyse_reproduces_engine_profiles(tmp_path):
    """Same frames, same sampler: profiles agree to float32 precision of the dump (1e-5 relative)."""
    scene = scene_from_dict({"name": "dump", "system": {"n_particles": 150, "length": 30.0, "width": 15.0,
                                                        "restitution": 0.9},
                             "run": {"equilibration_time": 2.0, "sampling_time": 6.0, "blocks": 3},
                             "measure": {"bins": 6, "trajectory_interval": 1.0, "velocity_bins": 10}})
    run_scene(scene, tmp_path / "run", quiet=True)
    dump = tmp_path / "run" / "lammps.lammpstrj"
    frames = list(frames_from_lammps_dump(dump, 30.0, 15.0, time_step(scene).dt))
    assert len(frames) == 9 and frames[-1].time == 8.0
    assert np.all(frames[-1].positions[:, 0] >= 0.5 - 1e-5)
    cols = analyse_dump(dump, tmp_path / "run" / "scene.toml", tmp_path / "analysed")
    assert main(dump, tmp_path / "run" / "scene.toml", tmp_path / "cli") == 0
    assert (tmp_path / "cli" / "profiles.csv").exists()
    engine = RunDir(tmp_path / "run").read_profiles()
    for name in ("density_ratio", "temperature", "temperature_plus", "mean_speed"):
        np.testing.assert_allclose(cols[name], engine[name], rtol=1e-5, err_msg=name)
