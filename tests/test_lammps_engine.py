"""The LAMMPS engine against analytic limits, itself, bare lmp and MPI (real LAMMPS, no mocks)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from granlmp.lammps import RunError, run_scene, time_step
from granlmp.lammps.contact import contact_time, head_on_restitution, predicted_max_overlap
from granlmp.lammps.driver import _atoms_lost, _classify
from granlmp.lammps.events import read_events, wall_tally
from granlmp.lammps.inputs import INPUT_FILE, command_line, input_variables, stress_every, write_data_file
from granlmp.lammps.loader import load_lammps
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict


def small_scene(**tables):
    base = {"name": "small", "system": {"n_particles": 200, "length": 40.0, "width": 20.0, "restitution": 0.95},
            "run": {"seed": 3, "equilibration_time": 5.0, "sampling_time": 10.0, "sample_interval": 1.0,
                    "blocks": 5},
            "measure": {"bins": 8, "velocity_bins": 20}}
    for table, values in tables.items():
        base.setdefault(table, {}).update(values)
    return scene_from_dict(base)


def head_on(restitution, steps_per_contact, phase, model="hooke", stiffness=1e5, speed=1.0):
    """Outgoing/incoming relative speed of a head-on two-disk collision in LAMMPS.

    ``phase`` in [0, 1) shifts the contact onset within a time step
    (:func:`granlmp.lammps.contact.head_on_restitution` at dt = t_c(2 speed) / steps).
    """
    dt = contact_time(model, stiffness, 2 * speed) / steps_per_contact
    return head_on_restitution(restitution, dt, phase, model, stiffness, speed)


def test_head_on_restitution_default_steps():
    """Effective restitution at the default 15 steps per contact is within 1.5% of (1 - r).

    The error depends on where in a time step the contact starts (measured
    -6.3% ... +6.7% of (1 - r) at r = 0.99, relative speed 2); averaged over 16 uniform phases,
    which is what a gas samples, it must be below 1.5%.  Deterministic, so the
    tolerance is the issue's requirement itself.
    """
    r = 0.99
    scene = small_scene()
    e = np.array([head_on(r, scene.lammps.steps_per_contact, (k + 0.5) / 16) for k in range(16)])
    rel = (e - r) / (1 - r)
    assert abs(rel.mean()) < 0.015, rel
    assert np.abs(rel).max() < 0.08, rel


def test_hertz_restitution_default_steps():
    """hertz at 15 steps per contact (dt from the contact time at v_rel = 6): mean restitution error < 2% of (1-r)."""
    r = 0.95
    e = np.array([head_on(r, 15, (k + 0.5) / 8, model="hertz", speed=3.0) for k in range(8)])
    assert abs(((e - r) / (1 - r)).mean()) < 0.02


def test_refuses_too_soft_stiffness():
    scene = small_scene(lammps={"stiffness": 500.0})
    with pytest.raises(RunError, match="lammps.stiffness"):
        time_step(scene)


def test_refuses_time_step_above_contact_time():
    scene = small_scene(lammps={"steps_per_contact": 1.5})
    with pytest.raises(RunError, match="lammps.steps_per_contact"):
        time_step(scene)
    with pytest.raises(RunError):
        run_scene(scene, "/tmp/never-written", quiet=True)


def test_engine_run_directory_and_balances(tmp_path):
    """A short run writes the whole run directory; the wall tallies are physical.

    Energy: dissipated = injected - Delta KE is bookkeeping, so checked is what
    is not: dissipation is positive for r < 1, and the far-wall pressure agrees
    with the kinetic estimate rho_wall <v_x^2> only roughly (factor 2; the
    test is against sign or unit errors, 10 time units are too short for more).
    """
    scene = small_scene()
    summary = run_scene(scene, tmp_path, quiet=True)
    rd = RunDir(tmp_path)
    assert summary["status"] == "complete"
    for name in ("scene.toml", "summary.json", "profiles.csv", "velocity_hist.npz", "timeseries.csv",
                 "lammps.log", "lammps.restart"):
        assert (tmp_path / name).exists(), name
    assert summary["max_overlap"] < 0.05 and summary["atoms_lost"] == 0
    assert summary["collisions_sampled"] > 100 and summary["wall_hits_sampled"] > 0
    assert summary["energy_dissipated"] > 0
    ts = rd.read_timeseries()
    assert len(ts["time"]) == 16 and ts["time"][-1] == pytest.approx(15.0)
    prof = rd.read_profiles()
    total = np.nansum(prof["density_ratio"]) * 2 / math.sqrt(3) * (40.0 / 8) * 20.0
    assert total == pytest.approx(200, rel=1e-9)
    assert np.all(prof["mean_free_path"][np.isfinite(prof["mean_free_path"])] > 0)
    p_kin = prof["density_ratio"][-1] * 2 / math.sqrt(3) * prof["temperature_x"][-1]
    assert 0.3 * p_kin < summary["pressure_far_wall"] < 3 * p_kin
    # the shared observables' blocking errors of the wall pressures and Z are there, and
    # 10 samples are too few for them to be trusted, which the summary says
    for key in ("pressure_far_wall_err", "pressure_far_wall_mid_err", "pressure_side_walls_err"):
        assert summary[key] > 0, key
    assert summary["pressure_errors_converged"] is False
    assert summary["compressibility_far_wall_mid"] > 0


def test_elastic_equilibrium_uniform():
    """r = 1, specular walls everywhere: energy is conserved and the density stays uniform.

    With every wall elastic T stays at its initial value: KE drift < 5e-3 (measured
    2.0e-3 over 15 time units: fix wall/reflect conserves energy only to O(dt)
    per reflection, the LAMMPS docs say, and the soft contacts store elastic
    energy at any instant); density per bin
    within 5 block errors of the mean (5 sigma: 8 bins, no false alarms).
    """
    scene = small_scene(system={"restitution": 1.0}, heated_wall={"kind": "specular"})
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        run_scene(scene, d, quiet=True)
        rd = RunDir(d)
        ts = rd.read_timeseries()
        prof = rd.read_profiles()
    ke = ts["kinetic_energy"]
    assert np.max(np.abs(ke - ke[0])) / ke[0] < 5e-3
    inner = prof["reachable_fraction"] == 1.0
    rho = prof["density_ratio"][inner]
    err = prof["density_ratio_err"][inner]
    assert np.all(np.abs(rho - rho.mean()) < 5 * err + 1e-12)


def test_resume_continues(tmp_path):
    scene = small_scene()
    run_scene(scene, tmp_path, quiet=True)
    summary = run_scene(scene, tmp_path, resume=True, quiet=True)
    assert summary["status"] == "complete"


def test_bare_lmp_matches_engine(tmp_path):
    """The input run by the bundled lmp and by the engine give the same profiles for the same seed.

    Same data file and -var values give the same trajectory, so the input's own
    fix ave/chunk output (samples at the same times; with norm none its columns
    are sums, so their ratios are the sampler's ratio of sums) must equal the
    engine's profiles to the 6 digits fix ave/chunk prints.
    """
    scene = small_scene()
    eng = tmp_path / "engine"
    run_scene(scene, eng, quiet=True)
    bare = tmp_path / "bare"
    bare.mkdir()
    write_data_file(bare / "initial.data", scene)
    variables = input_variables(scene, str(bare / "lammps"), start="data", data=str(bare / "initial.data"),
                                drive="lmp", events=0)
    lmp = __import__("shutil").which("lmp") or str(__import__("pathlib").Path(sys.executable).parent / "lmp")
    subprocess.run([lmp, "-in", str(INPUT_FILE), "-log", str(bare / "lammps.log"), "-screen", "none"]
                   + command_line(variables), check=True)
    rows = [ln.split() for ln in (bare / "lammps.profile").read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]
    # samples at k = 1..n only (a sample at k = 0 would change every ratio below)
    assert int(rows[0][2]) == scene.n_samples * scene.system.n_particles
    block = np.array([list(map(float, r)) for r in rows[1:1 + int(rows[0][1])]])
    prof = RunDir(eng).read_profiles()
    rho_c = 2 / math.sqrt(3)
    np.testing.assert_allclose(block[:, 3], prof["density_ratio"] * rho_c, rtol=2e-5)
    np.testing.assert_allclose(block[:, 4] / block[:, 2], prof["temperature_x"], rtol=2e-5)
    np.testing.assert_allclose(block[:, 5] / block[:, 2], prof["temperature_y"], rtol=2e-5)
    np.testing.assert_allclose(0.5 * block[:, 7] / block[:, 6], prof["temperature_plus"], rtol=5e-5)
    np.testing.assert_allclose(0.5 * block[:, 9] / block[:, 8], prof["temperature_minus"], rtol=5e-5)


def test_two_ranks_agree_with_one(tmp_path):
    """mpiexec -n 2 completes and its profiles agree with 1 rank within 4 combined block errors.

    Kept short (8 time units): on this shared 2-core machine two busy-polling
    MPI ranks slow down badly whenever a third process runs.
    """
    scene = small_scene(run={"equilibration_time": 2.0, "sampling_time": 6.0, "blocks": 3})
    one = run_scene(scene, tmp_path / "one", quiet=True)
    two = run_scene(scene, tmp_path / "two", quiet=True, n_procs=2)
    assert two["status"] == "complete" and two["n_particles"] == 200
    p1, p2 = RunDir(tmp_path / "one").read_profiles(), RunDir(tmp_path / "two").read_profiles()
    for col in ("density_ratio", "temperature"):
        tol = 4 * np.hypot(p1[f"{col}_err"], p2[f"{col}_err"])
        assert np.all(np.abs(p1[col] - p2[col]) < tol + 1e-9), col


def test_import_granlmp_does_not_import_lammps():
    code = ("import granlmp, granlmp.lammps, sys; "
            "from granlmp.lammps import analyse, contact, driver, events, inputs, launch, loader; "
            "print('lammps' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_sigterm_leaves_restart_and_interrupted(tmp_path):
    """SIGTERM during a run: the engine stops at the next sample interval, writes the restart, says interrupted."""
    import os
    import signal
    import time
    scene = small_scene(run={"sampling_time": 400.0, "blocks": 4})
    (tmp_path / "scene.toml").write_text(scene.to_toml())
    code = ("import sys; from granlmp.scene import load_scene; from granlmp.lammps import run_scene; "
            f"run_scene(load_scene(sys.argv[1]), sys.argv[2], quiet=True)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "scene.toml"), str(tmp_path / "run")])
    deadline = time.time() + 60
    while not (tmp_path / "run" / "timeseries.csv").exists() and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    os.kill(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=60) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert (tmp_path / "run" / "lammps.restart").exists()
    assert 0 < summary["simulated_time"] < 405.0
    rows_before = len(RunDir(tmp_path / "run").read_timeseries()["time"])
    assert rows_before == round(summary["simulated_time"]) + 1


def test_resume_after_interruption_completes(tmp_path):
    """An interrupted run resumed gives one timeseries row per interval and the full sampling window."""
    scene2 = small_scene(run={"sampling_time": 20.0})
    out = tmp_path / "second"
    (out).mkdir()
    import os
    import signal
    import time
    (out / "scene.toml").write_text(scene2.to_toml())
    code = ("import sys; from granlmp.scene import load_scene; from granlmp.lammps import run_scene; "
            "run_scene(load_scene(sys.argv[1]), sys.argv[2], quiet=True)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out / "scene.toml"), str(out)])
    deadline = time.time() + 60
    while time.time() < deadline:
        if (out / "timeseries.csv").exists() and len((out / "timeseries.csv").read_text().splitlines()) > 8:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGTERM)
    proc.wait(timeout=60)
    first = json.loads((out / "summary.json").read_text())
    resumed = run_scene(scene2, out, resume=True, quiet=True)
    assert resumed["status"] == "complete" and resumed["simulated_time"] == 25.0
    ts = RunDir(out).read_timeseries()
    np.testing.assert_allclose(ts["time"], np.arange(26.0))
    assert np.all(np.diff(ts["collisions"]) >= 0)
    assert resumed["sampling_time"] == 20.0
    assert first["status"] == "interrupted" and first["simulated_time"] < 25.0


@pytest.mark.slow
def test_mean_free_path_matches_reference_engine(tmp_path):
    """Elastic gas (r = 1) at area fraction 0.2 with the thermal wall: LAMMPS flights vs the exact engine.

    Measured: flight-weighted mean free path 0.9418 +- 0.0099 (LAMMPS) vs
    0.9440 +- 0.0095 (reference), -0.2% +- 1.5%.  Required: within 4 combined
    standard errors, overall and per bin.
    """
    import granlmp.reference.engine as reference
    scene = scene_from_dict({"name": "mfp", "system": {"n_particles": 400, "length": 40.0, "width": 40.0,
                                                       "restitution": 1.0},
                             "run": {"seed": 5, "equilibration_time": 20.0, "sampling_time": 100.0,
                                     "blocks": 10}, "measure": {"bins": 8}})
    reference.run_scene(scene, tmp_path / "ref", quiet=True)
    run_scene(scene, tmp_path / "lmp", quiet=True)
    a, b = RunDir(tmp_path / "ref").read_profiles(), RunDir(tmp_path / "lmp").read_profiles()
    tol = 4 * np.hypot(a["mean_free_path_err"], b["mean_free_path_err"])
    assert np.all(np.abs(a["mean_free_path"] - b["mean_free_path"]) < tol)
    ma = (a["mean_free_path"] * a["flights"]).sum() / a["flights"].sum()
    mb = (b["mean_free_path"] * b["flights"]).sum() / b["flights"].sum()
    assert abs(ma - mb) < 4 * 0.0137


def test_engine_tallies_equal_continuous_bare_dump(tmp_path):
    """The engine's per-interval event files give the same tallies as one continuous bare-lmp dump.

    Same data file and -var values give the same trajectory (measured: identical to the last
    digit; both re-seed the heated wall and recompute the forces at every interval), so
    energy, hits, impulses and collisions over the sampling window must agree to rounding:
    this checks that no event is lost or counted twice at interval boundaries.
    """
    scene = small_scene()
    bare = tmp_path / "bare"
    bare.mkdir()
    write_data_file(bare / "initial.data", scene)
    variables = input_variables(scene, str(bare / "lammps"), start="data", data=str(bare / "initial.data"),
                                drive="lmp", events=1)
    lmp = str(__import__("pathlib").Path(sys.executable).parent / "lmp")
    subprocess.run([lmp, "-in", str(INPUT_FILE), "-log", str(bare / "log"), "-screen", "none"]
                   + command_line(variables), check=True)
    ts = time_step(scene)
    start = round(scene.run.equilibration_time / scene.run.sample_interval) * ts.steps_per_sample
    steps, rows = read_events(bare / "lammps.walls.events", 11)
    tally = wall_tally(rows[steps > start], 0.5 * ts.dt, scene.system.length, scene.system.width)
    csteps, crows = read_events(bare / "lammps.contacts.events", 3)
    summary = run_scene(scene, tmp_path / "engine", quiet=True)
    assert summary["energy_injected"] == pytest.approx(tally.energy_injected, rel=1e-9)
    assert summary["wall_hits_sampled"] == tally.heated_hits
    assert summary["pressure_far_wall"] * 10.0 * 20.0 == pytest.approx(tally.impulse_far, rel=1e-9)
    assert summary["pressure_side_walls"] * 10.0 * 80.0 == pytest.approx(tally.impulse_side, rel=1e-9)
    # the summary's pressures are the sampler's (granlmp.analysis.measure.walls.WallObservable): momentum over
    # span x sampling time, the far wall's middle half spanning W/2
    assert summary["pressure_far_wall_mid"] * 10.0 * 10.0 == pytest.approx(tally.impulse_far_mid, rel=1e-9)
    assert 0 < tally.impulse_far_mid < tally.impulse_far
    assert summary["collisions_sampled"] == len(crows[csteps > start]) // 2


@pytest.mark.parametrize("model", ["hooke", "hertz"])
def test_contact_time_and_overlap_against_integration(model):
    """t_c and delta_max of the undamped contact, mu delta'' = -F(delta), mu = 1/2, to 1e-3."""
    from scipy.integrate import solve_ivp
    k, v = 1e5, 2.0
    force = (lambda d: k * d) if model == "hooke" else (lambda d: 0.5 * k * d ** 1.5)
    def rhs(t, y):
        return [y[1], -force(max(y[0], 0.0)) / 0.5]
    def out(t, y):
        return y[0]
    out.terminal, out.direction = True, -1
    sol = solve_ivp(rhs, [0, 1], [1e-12, v], events=out, rtol=1e-10, atol=1e-14, max_step=1e-5)
    assert sol.t_events[0][0] == pytest.approx(contact_time(model, k, v), rel=1e-3)
    assert sol.y[0].max() == pytest.approx(predicted_max_overlap(model, k, v), rel=1e-3)


@pytest.mark.parametrize("model", ["hooke", "hertz"])
def test_input_computes_the_engines_time_step(tmp_path, model):
    """Bare lmp with -var dt 0 computes dt from kn and spc itself: it must equal the engine's dt."""
    scene = small_scene(lammps={"normal_model": model})
    variables = input_variables(scene, str(tmp_path / "x"), start="random", drive="engine", events=0)
    variables["dt"] = "0"
    log = tmp_path / "log"
    lmp = str(__import__("pathlib").Path(sys.executable).parent / "lmp")
    subprocess.run([lmp, "-in", str(INPUT_FILE), "-log", str(log), "-screen", "none"] + command_line(variables),
                   check=True)
    import re
    dt = float(re.findall(r"^timestep\s+(\S+)", log.read_text(), re.M)[-1])
    assert dt == pytest.approx(time_step(scene).dt, rel=1e-9)


def test_two_ranks_interrupted(tmp_path):
    """SIGTERM to an MPI run (n_procs = 2): both ranks stop at the same interval, restart written, interrupted."""
    import os
    import signal
    import time
    scene = small_scene(run={"equilibration_time": 2.0, "sampling_time": 200.0, "blocks": 4})
    (tmp_path / "scene.toml").write_text(scene.to_toml())
    code = ("import sys; from granlmp.scene import load_scene; from granlmp.lammps import run_scene; "
            "run_scene(load_scene(sys.argv[1]), sys.argv[2], quiet=True, n_procs=2)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "scene.toml"), str(tmp_path / "run")])
    deadline = time.time() + 120
    ts = tmp_path / "run" / "timeseries.csv"
    while time.time() < deadline and not (ts.exists() and len(ts.read_text().splitlines()) > 3):
        time.sleep(0.2)
    os.kill(proc.pid, signal.SIGTERM)
    assert proc.wait(timeout=120) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "interrupted" and (tmp_path / "run" / "lammps.restart").exists()
    assert RunDir(tmp_path / "run").read_scene() == scene
    assert len(ts.read_text().splitlines()) == round(summary["simulated_time"]) + 2  # header, t = 0


def test_lost_atoms_message_from_real_lammps_error():
    """A real LAMMPS "Lost atoms" error becomes the engine's message, naming the cause and the keys to change.

    The engine's settings are validated so that a gas does not lose atoms (dt at
    least 5 steps per contact, overlap below 10% of d), so the error is made
    the way LAMMPS makes it: a disk shot out of a fixed box with no walls,
    under the engine's own ``thermo_modify lost error``.
    """
    lmp = load_lammps().lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
    try:
        lmp.commands_string("""
units lj
dimension 2
atom_style sphere
boundary f f p
region box block 0 10 0 10 -0.5 0.5
create_box 1 box
create_atoms 1 single 5 5 0
create_atoms 1 single 2 5 0
set type 1 diameter 1.0
set type 1 mass 1.0
velocity all set 0 0 0
set atom 1 vx 100.0
pair_style zero 1.0
pair_coeff * *
fix 1 all nve
fix 2 all enforce2d
timestep 0.01
thermo 1
thermo_modify lost error
""")
        with pytest.raises(Exception) as info:
            lmp.command("run 20")
    finally:
        lmp.close()
    assert _atoms_lost(info.value) == 1
    message = _classify(info.value)
    assert "lost atoms" in message.lower()
    assert "lammps.steps_per_contact" in message and "lammps.stiffness" in message


def test_no_contact_tracking_without_mean_free_path(tmp_path):
    """measure.mean_free_path = false: LAMMPS runs without contact tracking (no fix flight/tally,
    no compute contact/atom or contacts dump).

    The collision count is then not tracked (null in summary.json, empty in
    timeseries.csv, the mean free path column empty), while the wall tallies,
    which do not need contacts, are the same as with tracking for the same seed
    (the trajectory does not depend on what is measured).
    """
    tracked = run_scene(small_scene(), tmp_path / "tracked", quiet=True)
    scene = small_scene(measure={"mean_free_path": False})
    summary = run_scene(scene, tmp_path / "plain", quiet=True)
    assert summary["status"] == "complete" and summary["collisions_sampled"] is None
    assert not (tmp_path / "plain" / "lammps.contacts.events").exists()
    # the tracked run counts its contacts in fix flight/tally (the plugin), without the dump
    assert not (tmp_path / "tracked" / "lammps.contacts.events").exists()
    import re
    executed = [ln for ln in (tmp_path / "plain" / "lammps.log").read_text().splitlines()
                if not ln.lstrip().startswith("#")]
    assert not any(re.match(r"(compute\s+ncontact|dump\s+contacts|fix\s+ftally)\b", ln) for ln in executed)
    tracked_log = (tmp_path / "tracked" / "lammps.log").read_text().splitlines()
    assert any(re.match(r"fix\s+ftally\s+all\s+flight/tally\b", ln) for ln in tracked_log)
    ts = RunDir(tmp_path / "plain").read_timeseries()
    assert np.all(np.isnan(ts["collisions"]))
    assert np.all(np.isnan(RunDir(tmp_path / "plain").read_profiles()["mean_free_path"]))
    for key in ("energy_injected", "wall_hits_sampled", "pressure_far_wall", "pressure_side_walls"):
        assert summary[key] == pytest.approx(tracked[key], rel=1e-12), key
    assert tracked["collisions_sampled"] > 100


def test_stress_sampling_divides_the_interval():
    """The stress samples are uniform over every interval: their spacing divides it, near 6 contact times."""
    ts = time_step(small_scene())
    every = stress_every(ts, 15)
    assert ts.steps_per_sample % every == 0
    assert 45 <= every <= 180, (ts.steps_per_sample, every)
    prime = type("T", (), {"steps_per_sample": 2137})
    assert stress_every(prime, 15) in (1, 2137)
