"""reference_sim: whole runs through run_scene.

Compiled against interpreted (NUMBA_DISABLE_JIT=1 in a subprocess), resume equals
uninterrupted (in-process stop and a real SIGINT), the run directory contract,
the LAMMPS dump read by MDAnalysis, and inelastic collapse (TC model, watchdog).
"""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import granlmp.reference
from granlmp.rundir import SUMMARY_KEYS, RunDir, read_csv_columns
from granlmp.scene import scene_from_dict

REPO = Path(__file__).resolve().parents[1]
#: summary entries that depend on the wall clock or the execution mode
WALL_CLOCK_KEYS = {"wall_time_s", "collisions_per_second", "events_per_second", "engine_version",
                   "compiled", "kernel_seconds", "kernel_collisions_per_second", "setup_seconds",
                   "checkpoint_seconds", "output_seconds", "cpu_time_s", "collisions_per_cpu_second"}


def scene_dict(n=120, length=20.0, width=12.0, restitution=0.9, total=40.0, **tables):
    data = {"name": "runs", "system": {"n_particles": n, "length": length, "width": width,
                                       "restitution": restitution},
            "run": {"seed": 11, "equilibration_time": 10.0, "sampling_time": total - 10.0,
                    "sample_interval": 1.0, "blocks": 5},
            "measure": {"bins": 10, "trajectory_interval": 5.0}}
    for table, values in tables.items():
        data.setdefault(table, {}).update(values)
    return data


def assert_same_run(dir_a, dir_b):
    """Two run directories hold the same physics (wall-clock entries aside)."""
    sa, sb = RunDir(dir_a).read_summary(), RunDir(dir_b).read_summary()
    for key in sa:
        if key in WALL_CLOCK_KEYS:
            continue
        if isinstance(sa[key], float):
            assert sa[key] == pytest.approx(sb[key], rel=1e-12, abs=1e-14), key
        else:
            assert sa[key] == sb[key], key
    for name in ("profiles.csv", "timeseries.csv"):
        a, b = read_csv_columns(Path(dir_a) / name), read_csv_columns(Path(dir_b) / name)
        assert a.keys() == b.keys()
        for col in a:
            # flights of a block may be added in two parts after a resume: sums agree to round-off
            np.testing.assert_allclose(a[col], b[col], rtol=1e-12, atol=1e-14, equal_nan=True, err_msg=col)
    ha, hb = np.load(Path(dir_a) / "velocity_hist.npz"), np.load(Path(dir_b) / "velocity_hist.npz")
    for key in ha.files:
        np.testing.assert_allclose(ha[key], hb[key], rtol=1e-12, atol=1e-14, err_msg=key)
    assert (Path(dir_a) / "trajectory.lammpstrj").read_bytes() == (Path(dir_b) / "trajectory.lammpstrj").read_bytes()


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    scene = scene_from_dict(scene_dict())
    out = tmp_path_factory.mktemp("uninterrupted")
    summary = granlmp.reference.run_scene(scene, out, quiet=True, debug_overlaps=True)
    return scene, out, summary


def test_run_directory_contract(reference_run):
    scene, out, summary = reference_run
    assert summary["status"] == "complete"
    for key in SUMMARY_KEYS + ("collisions_per_second", "tc_collisions", "events"):
        assert key in summary, key
    for name in ("scene.toml", "summary.json", "profiles.csv", "velocity_hist.npz", "timeseries.csv",
                 "checkpoint.npz", "trajectory.lammpstrj"):
        assert (out / name).exists(), name
    assert RunDir(out).read_scene() == scene
    assert summary["max_overlap"] < 1e-9
    ts = RunDir(out).read_timeseries()
    np.testing.assert_allclose(ts["time"], np.arange(41.0))  # one row per sample interval from t = 0
    # energy budget along the time series: E(t) - E(0) = injected - dissipated (cumulative)
    np.testing.assert_allclose(ts["kinetic_energy"] - ts["kinetic_energy"][0],
                               ts["energy_injected"] - ts["energy_dissipated"], atol=1e-9)
    prof = RunDir(out).read_profiles()
    # eq. bcnorm normalisation: sum over bins of rho * bin width * W = N
    rho = prof["density_ratio"] * 2 / math.sqrt(3)
    assert (rho * (scene.system.length / 10) * scene.system.width).sum() == pytest.approx(120, rel=1e-12)
    assert np.isfinite(prof["mean_free_path"]).all()
    assert summary["pressure_far_wall"] > 0 and summary["pressure_side_walls"] > 0


def test_trajectory_reads_with_mdanalysis(reference_run):
    import MDAnalysis as mda

    scene, out, _ = reference_run
    u = mda.Universe(str(out / "trajectory.lammpstrj"), format="LAMMPSDUMP")
    assert u.atoms.n_atoms == scene.system.n_particles
    assert len(u.trajectory) == 9  # t = 0, 5, ..., 40
    u.trajectory[-1]
    pos = u.atoms.positions[np.argsort(u.atoms.ids), :2]
    assert (pos[:, 0] >= 0.5 - 1e-4).all() and (pos[:, 0] <= scene.system.length - 0.5 + 1e-4).all()
    assert u.atoms.velocities is not None


def test_resume_equals_uninterrupted(reference_run, tmp_path):
    scene, out, _ = reference_run
    stopped = granlmp.reference.run_scene(scene, tmp_path, quiet=True, debug_overlaps=True,
                                      _stop_requested=lambda sim: sim.time > 23.3)
    assert stopped["status"] == "interrupted" and stopped["simulated_time"] < 30.0
    summary = granlmp.reference.run_scene(None, tmp_path, resume=True, quiet=True)
    assert summary["status"] == "complete"
    assert_same_run(out, tmp_path)


def test_sigint_checkpoints_and_resumes(reference_run, tmp_path):
    # a real SIGINT to a running process: it finishes cleanly with status "interrupted";
    # the scene is the module's, made 60x longer so that the signal arrives mid-run
    scene, out, _ = reference_run
    long = scene_dict(total=2400.0)
    code = textwrap.dedent(f"""
        import sys, granlmp.reference
        from granlmp.scene import scene_from_dict
        s = granlmp.reference.run_scene(scene_from_dict({long!r}), sys.argv[1], quiet=True)
        print(s["status"])
    """)
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    ts = tmp_path / "timeseries.csv"
    deadline = time.time() + 60
    while time.time() < deadline and (not ts.exists() or len(ts.read_text().splitlines()) < 30):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert stdout.strip() == "interrupted"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["stop_reason"] == "signal"
    assert 0 < summary["simulated_time"] < 2400.0
    # the checkpoint continues: run to the end and compare with an uninterrupted run of the same scene
    # (only the first 40 time units are compared: the same seed gives the same start)
    resumed = granlmp.reference.run_scene(None, tmp_path, resume=True, quiet=True)
    assert resumed["status"] == "complete" and resumed["simulated_time"] == 2400.0
    ts_resumed = read_csv_columns(ts)
    ts_reference = RunDir(out).read_timeseries()
    assert len(ts_resumed["time"]) == 2401
    np.testing.assert_array_equal(ts_resumed["time"], np.arange(2401.0))
    for col in ("kinetic_energy", "collisions", "energy_injected"):
        np.testing.assert_allclose(ts_resumed[col][:41], ts_reference[col], rtol=1e-12, atol=1e-12)


def test_compiled_equals_interpreted(tmp_path):
    # the same kernels with NUMBA_DISABLE_JIT=1 (interpreter, Python lists) give the same
    # trajectory: both are IEEE double arithmetic in the same order, so the runs agree bit
    # for bit (a chaotic gas would amplify a single differing bit to O(1) within the run)
    data = scene_dict(n=60, length=12.0, width=10.0, restitution=0.98, total=30.0)
    code = textwrap.dedent(f"""
        import sys, granlmp.reference
        from granlmp.scene import scene_from_dict
        granlmp.reference.run_scene(scene_from_dict({data!r}), sys.argv[1], quiet=True)
    """)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "interpreted")], check=True, env=env,
                   cwd=REPO, timeout=300)
    granlmp.reference.run_scene(scene_from_dict(data), tmp_path / "compiled", quiet=True)
    interpreted = RunDir(tmp_path / "interpreted").read_summary()
    assert interpreted["compiled"] is False
    assert interpreted["collisions"] > 2000
    assert_same_run(tmp_path / "interpreted", tmp_path / "compiled")


@pytest.mark.parametrize("restitution", [0.5, 0.0])
def test_collapse_tc_model_finishes(restitution, tmp_path):
    # a dense (area fraction 0.79) heated gas at r = 0.5 and r = 0: without TC inelastic
    # collapse stops time within ~1 time unit; with tc = 1e-6 the run finishes, and the
    # collisions made elastic by the TC rule are counted
    data = scene_dict(n=200, length=20.0, width=10.0, restitution=restitution, total=20.0,
                      reference={"tc": 1e-6, "watchdog_events": 20_000},
                      measure={"trajectory_interval": 0.0})
    summary = granlmp.reference.run_scene(scene_from_dict(data), tmp_path, quiet=True)
    assert summary["status"] == "complete"
    assert summary["tc_collisions"] > 1000
    assert summary["tc_collisions"] < summary["collisions"]


@pytest.mark.parametrize("restitution", [0.5, 0.0])
def test_collapse_without_tc_stops_with_watchdog(restitution, tmp_path):
    data = scene_dict(n=200, length=20.0, width=10.0, restitution=restitution, total=20.0,
                      reference={"tc": 0.0, "watchdog_events": 20_000},
                      measure={"trajectory_interval": 0.0})
    with pytest.raises(granlmp.reference.RunError, match="watchdog: 20000 consecutive events") as err:
        granlmp.reference.run_scene(scene_from_dict(data), tmp_path, quiet=True)
    assert "\n" not in str(err.value)
    summary = RunDir(tmp_path).read_summary()
    assert summary["status"] == "interrupted" and summary["stop_reason"] == "watchdog"
    assert summary["simulated_time"] < 20.0
    assert (tmp_path / "checkpoint.npz").exists()


def test_the_collector_is_given_back_as_it_was(tmp_path):
    """run_scene turns the cyclic collector off for its set-up and freezes the set-up's objects
    for its loop (engine.collector_spared); after a run, a failed run and a run in a process
    whose owner froze its objects, the collector is as it was."""
    import gc
    assert gc.isenabled() and gc.get_freeze_count() == 0
    granlmp.reference.run_scene(scene_from_dict(scene_dict(n=40, total=20.0)), tmp_path / "a", quiet=True)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    data = scene_dict(n=200, length=20.0, width=10.0, restitution=0.0, total=20.0,
                      reference={"tc": 0.0, "watchdog_events": 20_000}, measure={"trajectory_interval": 0.0})
    with pytest.raises(granlmp.reference.RunError, match="watchdog"):
        granlmp.reference.run_scene(scene_from_dict(data), tmp_path / "b", quiet=True)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    gc.freeze()  # the owner's freeze is kept
    try:
        frozen = gc.get_freeze_count()
        granlmp.reference.run_scene(scene_from_dict(scene_dict(n=40, total=20.0)), tmp_path / "c", quiet=True)
        assert gc.isenabled() and gc.get_freeze_count() > 0.9 * frozen  # not given back (freed ones leave it)
    finally:
        gc.unfreeze()
    gc.disable()  # a collector that was off stays off
    try:
        granlmp.reference.run_scene(scene_from_dict(scene_dict(n=40, total=20.0)), tmp_path / "d", quiet=True)
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_resume_without_checkpoint_is_a_run_error(tmp_path):
    with pytest.raises(granlmp.reference.RunError, match="no checkpoint"):
        granlmp.reference.run_scene(None, tmp_path, resume=True)


def test_wall_pressures_equal_the_engine_counters(tmp_path):
    # the far wall, its middle half and the side walls come from the sampler's WallObservable
    # (sum over sample intervals); they equal the kernel's cumulative momentum counters over
    # span x sampling time (the formula the engine used before) to round-off.  With no
    # equilibration the counters at the start of the window are zero.
    data = scene_dict(run={"equilibration_time": 0.0, "sampling_time": 40.0},
                      measure={"trajectory_interval": 0.0})
    seen = []
    summary = granlmp.reference.run_scene(scene_from_dict(data), tmp_path, quiet=True,
                                      _stop_requested=lambda sim: bool(seen.append(sim)))
    c = seen[-1].counters()
    length, width, sampling = 20.0, 12.0, summary["sampling_time"]
    assert sampling == 40.0
    for key, span in (("far_wall", width), ("far_wall_mid", 0.5 * width), ("side_walls", 2.0 * length)):
        assert summary[f"pressure_{key}"] > 0
        assert summary[f"pressure_{key}"] == pytest.approx(c[f"momentum_{key}"] / (span * sampling), rel=1e-12), key


def test_granlmp_run_imports_no_workflow_fit_or_plot(tmp_path):
    # a run loads what it runs: not the workflows (whose fits import scipy.optimize), not
    # scipy.stats (the M-test's quantiles are written out), matplotlib or MDAnalysis; numba
    # itself imports scipy.linalg for its BLAS check (profiles.png, which --no-figure spares, is
    # what loads matplotlib)
    data = scene_dict(n=40, total=20.0, measure={"trajectory_interval": 0.0})
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from granlmp import cli
        from granlmp.scene import scene_from_dict
        Path(sys.argv[1], "scene.toml").write_text(scene_from_dict({data!r}).to_toml())
        assert cli.main(["run", str(Path(sys.argv[1], "scene.toml")), "--out", sys.argv[1] + "/run", "--quiet",
                         "--no-figure"]) == 0
        print(" ".join(sorted(sys.modules)))
    """)
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, cwd=REPO,
                         timeout=300, check=True)
    loaded = set(out.stdout.split())
    assert "reference_sim.sampling" in loaded and (tmp_path / "run" / "summary.json").exists()
    for name in ("granlmp.workflows", "granlmp.analysis.fitting.fits", "scipy.stats", "scipy.optimize", "matplotlib", "MDAnalysis"):
        assert name not in loaded, name
