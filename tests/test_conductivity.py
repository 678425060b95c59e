"""The thermal far wall, its bookkeeping, and the measured conductivity table (issue 22).

Closed forms: a thermal wall re-emits with P(|v_x|) = (|v_x|/T) exp(-v_x^2/2T) and v_y ~ N(0, T), so
v_x^2/(2T) is exponential of mean 1, <v_y^2> = T and the mean energy of an emitted disk is 3T/2.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from granlmp.analysis.stats.balance import energy_balance
from granlmp.analysis.theory import enskog, transport_measured
from granlmp.checkpoint import scene_digest
from granlmp.errors import InputError
from granlmp.lammps.inputs import input_variables
from granlmp.placement import STREAM_ENGINE, initial_state, rng_streams
from granlmp.reference import run_scene
from granlmp.reference.params import params_from_scene
from granlmp.rundir import RunDir
from granlmp.scene import SceneError, load_scene, scene_from_dict
from granlmp.workflows import conductivity_table
from reference_sim import core
from reference_sim.params import EngineParams
from reference_sim.simulation import Simulation


def _scene(far: dict | None, **run):
    data = {"name": "fourier", "system": {"n_particles": 150, "length": 24.0, "width": 16.0, "restitution": 1.0},
            "run": {"seed": 11, "equilibration_time": 100.0, "sampling_time": 600.0, "sample_interval": 1.0,
                    "blocks": 10, **run},
            "measure": {"bins": 12, "velocity_histograms": False}}
    if far is not None:
        data["far_wall"] = far
    return scene_from_dict(data)


# ----- the scene -----------------------------------------------------------------------------
def test_far_wall_validated_with_its_key_and_range():
    for far, key, allowed in (({"kind": "hot"}, "far_wall.kind", "'elastic', 'thermal'"),
                              ({"kind": "thermal", "temperature": 0.0}, "far_wall.temperature", "> 0.0"),
                              ({"kind": "thermal", "temperature": -1.0}, "far_wall.temperature", "> 0.0")):
        with pytest.raises(SceneError) as err:
            _scene(far)
        assert err.value.key == key and allowed in str(err.value) and "\n" not in str(err.value)


def test_default_far_wall_keeps_the_canonical_form_and_digest():
    for path in ("inputs/scenes/demo.toml", "tests/scenes/reliability_tiny.toml"):
        scene = load_scene(path)
        assert "far_wall" not in scene.to_dict()
        explicit = scene.with_overrides({"far_wall.kind": "elastic", "far_wall.temperature": 1.0})
        assert explicit == scene and scene_digest(explicit) == scene_digest(scene)
    assert scene_digest(load_scene("inputs/scenes/demo.toml")) == DEMO_DIGEST
    assert scene_digest(load_scene("tests/scenes/reliability_tiny.toml")) == TINY_DIGEST
    thermal = load_scene("inputs/scenes/demo.toml").with_overrides({"far_wall.kind": "thermal"})
    assert thermal.to_dict()["far_wall"] == {"kind": "thermal", "temperature": 1.0}
    assert scene_digest(thermal) != DEMO_DIGEST


#: scene_digest before the far wall (commit 3c014d9)
DEMO_DIGEST = "6a148a2846e7a6cbbe718b58bff7aeda356e48cd537f2d7e4f99cf081ddc378e"
TINY_DIGEST = "ef6765f42ddd46ebb168df6e10ae912c1c12d5e2068a9b0db15e88b2240961d6"


# ----- bit identity of the default scenes ----------------------------------------------------------
def _old_api_params(scene):
    """EngineParams as a caller made them before the far wall existed (no far-wall arguments)."""
    s, w, ref = scene.system, scene.heated_wall, scene.reference
    return EngineParams(n_particles=s.n_particles, length=s.length, width=s.width, restitution=s.restitution,
                        wall_kind=w.kind, wall_temperature=w.temperature, accommodation=w.accommodation, tc=ref.tc,
                        watchdog_window=ref.watchdog_window, watchdog_events=ref.watchdog_events,
                        bins=scene.measure.bins, blocks=scene.run.blocks, flights=False, flights_from=0.0,
                        rng=rng_streams(scene.run.seed)[STREAM_ENGINE])


def test_default_scene_runs_bit_identical_to_before_the_far_wall():
    # golden values from the engine of commit 3c014d9 (the same script on both versions: identical)
    import hashlib

    scene = load_scene("tests/scenes/reliability_tiny.toml")
    pos, vel = initial_state(scene)
    sim = Simulation(_old_api_params(scene), pos, vel)
    sim.advance(50.0, 10**9)
    c = sim.counters()
    state = np.concatenate([sim.positions_at(50.0).ravel(), sim.velocities().ravel()])
    assert (c["collisions"], c["heated_wall_hits"], c["far_wall_hits"]) == (770, 54, 76)
    assert c["energy_injected"] == 47.088472415557405 and c["energy_far_wall"] == 0.0
    assert int(sim.kernel_arrays()["cnt"][core.C_RNG]) == 162  # no extra random draw
    assert hashlib.sha256(state.tobytes()).hexdigest() == \
        "a2e2b9c7e6fdc5f0f9566e34d5654237a5d69593d8e028ddedee872b39a90d0f"
    # the adapter gives a default scene the far wall the engine had before (elastic)
    adapted = dataclasses.replace(params_from_scene(scene), flights=False, flights_from=0.0)
    assert adapted == _old_api_params(scene) and adapted.far_wall_kind == "elastic"


# ----- the emission law --------------------------------------------------------------------------
def test_far_wall_emits_flux_weighted_normal_and_gaussian_tangential_velocities():
    """One disk between a specular heated wall and the thermal far wall: between two far-wall hits it
    keeps the velocity it was emitted with (specular walls only flip signs)."""
    t_far = 0.6
    params = EngineParams(n_particles=1, length=3.0, width=3.0, restitution=1.0, wall_kind="specular",
                          wall_temperature=1.0, accommodation=0.5, tc=0.0, watchdog_window=1e-9,
                          watchdog_events=10**6, bins=1, blocks=2, flights=False, flights_from=0.0,
                          rng=np.random.default_rng(20261225), far_wall_kind="thermal", far_wall_temperature=t_far)
    sim = Simulation(params, np.array([[1.5, 1.5]]), np.array([[1.0, 0.3]]))
    vx, vy, hits = [], [], 0
    while len(vx) < 4000:
        sim.advance(math.inf, 1)
        c = sim.counters()
        if c["far_wall_hits"] > hits:
            hits = c["far_wall_hits"]
            v = sim.velocities()[0]
            vx.append(v[0])
            vy.append(v[1])
    vx, vy = np.array(vx), np.array(vy)
    n = len(vx)
    assert np.all(vx < 0)  # towards -x
    u = vx ** 2 / (2 * t_far)  # exponential of mean 1 (flux-weighted Maxwellian)
    assert abs(u.mean() - 1.0) < 4 / math.sqrt(n)
    assert stats.kstest(u, "expon").pvalue > 1e-3
    assert abs(np.mean(vy ** 2) / t_far - 1.0) < 4 * math.sqrt(2.0 / n)
    assert stats.kstest(vy / math.sqrt(t_far), "norm").pvalue > 1e-3
    energy = 0.5 * (vx ** 2 + vy ** 2)  # <v_x^2>/2 = T, <v_y^2>/2 = T/2
    assert abs(energy.mean() / (1.5 * t_far) - 1.0) < 4 * energy.std() / (1.5 * t_far) / math.sqrt(n)


# ----- steady states -----------------------------------------------------------------------------
def _run(tmp_path, far, name, **run):
    scene = _scene(far, **run)
    summary = run_scene(scene, tmp_path / name, quiet=True)
    rd = RunDir(tmp_path / name)
    return scene, summary, rd.read_profiles(), rd.read_timeseries()


@pytest.fixture(scope="module")
def gradient_run(tmp_path_factory):
    """A steady elastic gradient between the walls at T = 1 and 0.5 (about 3 s)."""
    return _run(tmp_path_factory.mktemp("fourier"), {"kind": "thermal", "temperature": 0.5}, "gradient",
                sampling_time=2000.0)


def test_equal_wall_temperatures_give_uniform_temperature_and_no_net_flux(tmp_path):
    scene, summary, prof, ts = _run(tmp_path, {"kind": "thermal", "temperature": 1.0}, "equal")
    t, err = prof["temperature"], prof["temperature_err"]
    chi2 = float(np.sum(((t - 1.0) / err) ** 2))
    assert chi2 < stats.chi2.ppf(0.999, len(t)), chi2  # T = 1 in every bin within its error
    bal = energy_balance(ts, scene.run.equilibration_time, scene.run.blocks)
    assert abs(bal.injected_rate) < 4 * bal.injected_rate_err
    far_rate = summary["energy_far_wall"] / summary["sampling_time"]
    assert abs(far_rate) < 4 * bal.injected_rate_err


def test_two_walls_balance_in_a_steady_elastic_gradient(gradient_run):
    scene, summary, prof, ts = gradient_run
    teq = scene.run.equilibration_time
    # exact bookkeeping: r = 1, so what the walls exchanged is the change of kinetic energy
    ke = ts["kinetic_energy"]
    k0 = int(np.argmin(np.abs(ts["time"] - teq)))
    exchanged = summary["energy_injected"] + summary["energy_far_wall"]
    assert exchanged == pytest.approx(ke[-1] - ke[k0], abs=1e-9 * summary["energy_injected"])
    # steady: the heat in at x = 0 leaves at x = L, within the flux's block error
    bal = energy_balance(ts, teq, scene.run.blocks)
    q_far = -summary["energy_far_wall"] / summary["sampling_time"]
    assert bal.injected_rate > 5 * bal.injected_rate_err  # a flux is resolved
    assert abs(bal.injected_rate - q_far) < 3 * bal.injected_rate_err
    t = prof["temperature"]
    assert t[0] > t[-1] + 0.2  # hot to cold


def test_resume_of_a_thermal_far_wall_run_is_exact_and_old_snapshots_restore():
    scene = _scene({"kind": "thermal", "temperature": 0.5})
    params = params_from_scene(scene)
    pos, vel = initial_state(scene)
    straight = Simulation(params, pos, vel)
    straight.advance(20.0, 10**9)
    resumed = Simulation(params, pos, vel)
    resumed.advance(10.0, 10**9)
    resumed = Simulation.restore(params, resumed.snapshot())
    resumed.advance(20.0, 10**9)
    assert np.array_equal(straight.positions_at(20.0), resumed.positions_at(20.0))
    assert straight.counters() == resumed.counters() and straight.counters()["energy_far_wall"] < 0
    # a snapshot of before the far wall's slots (prm 12, iprm 8, acc 10) restores as elastic
    elastic = params_from_scene(_scene(None))
    sim = Simulation(elastic, pos, vel)
    sim.advance(5.0, 10**9)
    snap = sim.snapshot()
    old = dict(snap, arrays=dict(snap["arrays"]))
    for k, n in (("prm", core.N_PRM_V2), ("iprm", core.N_IPRM_V2), ("acc", core.N_ACC_V2)):
        old["arrays"][k] = snap["arrays"][k][:n]
    a, b = Simulation.restore(elastic, snap), Simulation.restore(elastic, old)
    a.advance(10.0, 10**9)
    b.advance(10.0, 10**9)
    assert np.array_equal(a.positions_at(10.0), b.positions_at(10.0))
    with pytest.raises(ValueError, match="far_wall"):  # an old snapshot is never a thermal far wall's
        Simulation.restore(params, old)


# ----- the LAMMPS engine -------------------------------------------------------------------------
def test_lammps_refuses_a_thermal_far_wall_in_one_line():
    with pytest.raises(InputError) as err:
        input_variables(_scene({"kind": "thermal", "temperature": 0.7}), "lammps")
    assert str(err.value) == ("far_wall.kind = thermal: the LAMMPS engine supports only the elastic far wall; "
                              "use engine reference")
    assert input_variables(_scene(None), "lammps")["N"] == "150"


# ----- the table and its loader ------------------------------------------------------------------
def _write_table(path, rows):
    names = transport_measured.COLUMNS
    lines = ["# test", ",".join(names)]
    for r in rows:
        full = dict.fromkeys(names, "1.0") | {k: repr(v) for k, v in r.items()}
        lines.append(",".join(full[k] for k in names))
    path.write_text("\n".join(lines) + "\n")


def _good_rows():
    return [{"area_fraction": 0.1, "conductivity_factor": 1.2, "enskog_factor": 1.19, "conductivity_factor_err": 0.03,
             "area_fraction_err": 1e-4, "temperature": 0.75, "temperature_err": 1e-3},
            {"area_fraction": 0.3, "conductivity_factor": 2.2, "enskog_factor": 2.0, "conductivity_factor_err": 0.05,
             "area_fraction_err": 1e-4, "temperature": 0.8, "temperature_err": 1e-3}]


def test_loader_interpolates_and_refuses_outside_the_table(tmp_path):
    path = tmp_path / "good.csv"
    _write_table(path, _good_rows())
    f, e = transport_measured.conductivity_factor(np.array([0.1, 0.3]), path, with_error=True)
    assert f == pytest.approx([1.2, 2.2]) and e == pytest.approx([0.03, 0.05])
    mid = transport_measured.conductivity_factor(0.2, path)
    assert 1.2 < mid < 2.2  # monotone between monotone points
    def reference(phi):
        return enskog.conductivity_factor(phi, contact="measured")
    g = transport_measured.conductivity_factor(np.array([0.1, 0.3]), path, reference=reference)
    assert g == pytest.approx([1.2 * reference(0.1) / 1.19, 2.2 * reference(0.3) / 2.0])
    with pytest.raises(transport_measured.TableError, match=r"0.35 is outside .* allowed \[0.1000, 0.3000\]"):
        transport_measured.conductivity_factor(0.35, path)


@pytest.mark.parametrize("column,value", [("conductivity_factor", math.nan), ("conductivity_factor", -1.0),
                                          ("area_fraction", 0.9), ("conductivity_factor_err", 0.0),
                                          ("temperature", math.inf)])
def test_loader_rejects_a_bad_value_naming_its_row_and_column(tmp_path, column, value):
    rows = _good_rows()
    rows[1][column] = value
    path = tmp_path / "bad.csv"
    _write_table(path, rows)
    with pytest.raises(transport_measured.TableError, match=f"line 4, column {column}:"):
        transport_measured.read_table(path)


def test_loader_rejects_a_missing_or_foreign_file(tmp_path):
    with pytest.raises(transport_measured.TableError, match="no measured conductivity"):
        transport_measured.read_table(tmp_path / "none.csv")
    (tmp_path / "eos.csv").write_text("area_fraction,compressibility\n0.3,2.0\n0.5,4.0\n")
    with pytest.raises(transport_measured.TableError, match="not a measured conductivity table"):
        transport_measured.read_table(tmp_path / "eos.csv")


def test_the_package_table_reads_and_enskog_takes_it_on_request():
    t = transport_measured.read_table()
    assert len(t.area_fraction) >= 6 and t.area_fraction[0] < 0.06 and t.area_fraction[-1] > 0.6
    phi = np.linspace(0.02, float(t.area_fraction[-1]), 7)
    default = enskog.conductivity_factor(phi, contact="measured")
    measured = enskog.conductivity_factor(phi, contact="measured", conductivity="measured")
    assert np.array_equal(default, enskog.conductivity_factor(phi, contact="measured", conductivity="enskog"))
    ratio = transport_measured.ratio_to_enskog(t.area_fraction)
    assert measured / default == pytest.approx(np.interp(np.clip(phi, t.area_fraction[0], None), t.area_fraction,
                                                         ratio), rel=0.03)
    closure = enskog.EnskogClosure(0.99, contact="measured", conductivity="measured")
    plain = enskog.EnskogClosure(0.99, contact="measured")
    eps = np.array([0.5, 1.0, 3.0])
    (a_m, b_m), (a_e, b_e) = closure.flux_coefficients(eps), plain.flux_coefficients(eps)
    phi_eps = enskog._eos.AREA_FRACTION_CLOSE / (1 + eps)
    assert np.array_equal(b_m, b_e)  # only the conductivity changes
    assert a_m / a_e == pytest.approx(enskog.measured_conductivity_factor(phi_eps)
                                      / enskog.conductivity_factor(phi_eps, contact="measured"))
    with pytest.raises(enskog.HydroError, match="conductivity: must be one of"):
        enskog.EnskogClosure(0.99, conductivity="fitted")
    # beyond the table: the end's ratio held (an extrapolation), at freezing and beyond; a non-finite
    # area fraction refused
    top = float(t.area_fraction[-1])
    for beyond in (0.70, 0.80):
        held = enskog.measured_conductivity_factor(beyond) / enskog.conductivity_factor(beyond, contact="measured")
        assert held == pytest.approx(float(transport_measured.ratio_to_enskog(top)))
    with pytest.raises(enskog.HydroError, match="must be finite"):
        enskog.measured_conductivity_factor(float("nan"))


#: Systematic of the dilute comparison: the first Sonine approximation kappa_0 = (2/d) sqrt(T/pi) (Gass,
#: J. Chem. Phys. 54, 1898 (1971); Chapman & Cowling) is low by the higher Sonine terms (2.5% for hard
#: spheres in 3D, Chapman & Cowling ch. 10; taken here as 3% for disks, not computed), plus the Knudsen
#: correction (lambda / central window)^2 < 1% at L >= 25 mean free paths.
DILUTE_SYSTEMATIC = 0.04


def test_the_dilute_point_agrees_with_chapman_enskog():
    t = transport_measured.read_table()
    k = int(np.argmin(t.area_fraction))
    assert t.area_fraction[k] < 0.06
    ratio = t.conductivity_factor[k] / t.enskog_factor[k]
    err = t.conductivity_factor_err[k] / t.enskog_factor[k]
    assert abs(ratio - 1.0) < 3 * err + DILUTE_SYSTEMATIC, (ratio, err)


def test_the_workflow_reads_a_run(gradient_run):
    """measure() on a short Fourier run: kappa from both walls' flux and the central gradient, near Enskog's."""
    scene, summary, prof, ts = gradient_run
    task = conductivity_table.RunTask("fourier_s11", scene, "reference", None,
                                      extra={"scene": "fourier.toml", "point": "fourier"})
    m = conductivity_table.measure(task, summary, prof, ts)
    mask = conductivity_table.central_bins(prof, scene.system.length)
    assert 0 < mask.sum() < len(mask) and m["central_from"] >= 0.25 * scene.system.length
    assert m["gradient"] < 0 and m["heat_flux"] > 0
    enskog_factor = float(enskog.conductivity_factor(m["area_fraction"], contact="measured"))
    assert abs(m["factor"] / enskog_factor - 1) < 5 * m["factor_err"] / enskog_factor + 0.2


@pytest.mark.slow
def test_a_fresh_dilute_run_agrees_with_chapman_enskog(tmp_path):
    """The campaign's dilute scene, one seed of its own (about 30 s): kappa / kappa_0 against Enskog's
    factor at the central area fraction, within 3 of its errors plus DILUTE_SYSTEMATIC."""
    scene = load_scene("inputs/scenes/conductivity/phi0.05.toml").with_overrides({"run.seed": 77})
    task = conductivity_table.RunTask("phi0.05_s77", scene, "reference", tmp_path / "run",
                                      extra={"scene": "phi0.05.toml", "point": "phi0.05"})
    summary = run_scene(scene, task.out, quiet=True)
    rd = RunDir(task.out)
    m = conductivity_table.measure(task, summary, rd.read_profiles(), rd.read_timeseries())
    assert abs(m["heat_flux_hot"] - m["heat_flux_far"]) < 3 * m["heat_flux_err"]
    reference = float(enskog.conductivity_factor(m["area_fraction"], contact="measured"))
    # the seeds' scatter ran up to ~2x the block error in the campaign (the CSV's header): allow it
    assert abs(m["factor"] / reference - 1) < 3 * 2 * m["factor_err"] / reference + DILUTE_SYSTEMATIC


def test_an_interrupted_thermal_far_wall_run_resumes_to_the_same_result(tmp_path):
    scene = _scene({"kind": "thermal", "temperature": 0.5}, sampling_time=300.0)
    whole = run_scene(scene, tmp_path / "whole", quiet=True)
    cut = run_scene(scene, tmp_path / "cut", quiet=True, _stop_requested=lambda sim: sim.time > 250.0)
    assert cut["status"] == "interrupted"  # inside the sampling window, after the far wall's tally started
    resumed = run_scene(None, tmp_path / "cut", resume=True, quiet=True)
    for key in ("energy_injected", "energy_far_wall", "collisions", "far_wall_hits_sampled", "kinetic_energy"):
        assert resumed[key] == whole[key], key
    a, b = RunDir(tmp_path / "whole").read_profiles(), RunDir(tmp_path / "cut").read_profiles()
    assert np.array_equal(a["temperature"], b["temperature"])


def test_the_tables_enskog_factor_is_todays():
    """The conductivity table's ratio to Enskog is against Enskog's factor with the measured contact value
    of the EOS table shipped beside it: a remade EOS table needs the conductivity table collected again
    (``python -m granlmp.workflows.conductivity_table --out DIR --seeds 4 --trajectory-interval 10 --collect``), else the
    closure's measured conductivity (ratio x today's Enskog factor) is not the measured one."""
    t = transport_measured.read_table()
    today = enskog.conductivity_factor(t.area_fraction, contact="measured")
    assert np.allclose(t.enskog_factor, today, rtol=1e-9), np.max(np.abs(t.enskog_factor / today - 1))
    inside = enskog.measured_conductivity_factor(t.area_fraction)
    assert np.allclose(inside, t.conductivity_factor, rtol=1e-9)  # the closure's kappa is the measured kappa


# ----- c of the 8 d bulk, from trajectory frames ---------------------------------------------------
@pytest.fixture(scope="module")
def frame_runs(tmp_path_factory):
    """Two seeds of the campaign's phi0.60 scene, shortened (30 + 100 time units, about 2 s each), with a
    trajectory frame at every sample: the campaign's ``--trajectory-interval`` path."""
    out = tmp_path_factory.mktemp("frames")
    todo = conductivity_table.tasks(out, ["phi0.60"], seeds=2, trajectory_interval=2.0)
    for t in todo:
        run_scene(t.scene.with_overrides({"run.equilibration_time": 30.0, "run.sampling_time": 100.0}), t.out, quiet=True)
    return out, todo


def test_the_frames_c_is_the_summarys_at_3d_and_measure_takes_the_8d_one(frame_runs):
    """Cross-check of the two estimators: c from the frames at the summary's 3 d margin and x range is
    side_wall_ratio's (the summary's bulk density over the profile's), within 3 of the frames' block error
    (measured: 0.06 errors apart); with frames, measure() takes c of the 8 d bulk, and the central area
    fraction and the factor scale with c (q per unit width and phi are both times c)."""
    out, todo = frame_runs
    t = todo[0]
    rd = RunDir(t.out)
    scene, summary, prof, ts = rd.read_scene(), rd.read_summary(), rd.read_profiles(), rd.read_timeseries()
    length, margin = scene.system.length, summary["bulk_margin"]
    c3 = conductivity_table.side_wall_ratio(summary, prof, scene)
    f3 = conductivity_table.frames_side_wall_ratio(t.out, scene, summary, (margin, length - margin), margin=margin)
    assert f3["frames"] >= 50 and f3["x_range"] == (margin, length - margin)
    assert abs(f3["ratio"] - c3) < 3 * f3["ratio_err"], (f3, c3)
    f8 = conductivity_table.frames_side_wall_ratio(t.out, scene, summary, conductivity_table.central_range(prof, scene))
    assert f8["x_range"][0] >= conductivity_table.BULK_MARGIN and f8["x_range"][1] <= length - conductivity_table.BULK_MARGIN
    task = dataclasses.replace(t, scene=scene)
    m = conductivity_table.measure(task, summary, prof, ts)
    assert m["bulk_margin"] == conductivity_table.BULK_MARGIN and m["side_wall_ratio"] == f8["ratio"]
    no_frames = conductivity_table.measure(dataclasses.replace(task, out=None), summary, prof, ts)
    assert no_frames["bulk_margin"] == margin and no_frames["side_wall_ratio"] == c3
    k = f8["ratio"] / c3
    assert m["area_fraction"] == pytest.approx(no_frames["area_fraction"] * k, rel=1e-12)
    assert m["factor"] == pytest.approx(no_frames["factor"] * k, rel=1e-12)


def test_the_header_states_what_the_8d_bulk_changed_per_point(frame_runs):
    """correction_note: the same runs' row with the summary's 3 d c against the row with the frames' 8 d c,
    c's ratio, phi and the factor before and after, the factor's shift in units of its error (computed)."""
    out, todo = frame_runs
    got = []
    for t in todo:
        rd = RunDir(t.out)
        task = dataclasses.replace(t, scene=rd.read_scene())
        args = (rd.read_summary(), rd.read_profiles(), rd.read_timeseries())
        got.append((conductivity_table.measure(task, *args), conductivity_table.measure(task, *args, frames=False)))
    after = conductivity_table.combine([a for a, _ in got], todo[0].scene)
    before = conductivity_table.combine([b for _, b in got], todo[0].scene)
    assert after["bulk_margin"] == conductivity_table.BULK_MARGIN and before["bulk_margin"] == 3.0
    (line,) = conductivity_table.correction_note([before], [after, dict(after, scene="elsewhere.toml")])
    k = after["side_wall_ratio"] / before["side_wall_ratio"]
    shift = (after["conductivity_factor"] / before["conductivity_factor"] - 1) / (
        after["conductivity_factor_err"] / after["conductivity_factor"])
    for text in (f"phi {before['area_fraction']:.4f} -> {after['area_fraction']:.4f}", f"(c {k - 1:+.2%})",
                 f"{before['conductivity_factor']:.4f} -> {after['conductivity_factor']:.4f} ({shift:+.2f} of its error)"):
        assert text in line, (text, line)
    # each run's factor, its error and its area fraction scale with its own c (q per unit width); the gradient not
    for a, b in got:
        kk = a["side_wall_ratio"] / b["side_wall_ratio"]
        for key in ("factor", "factor_err", "area_fraction"):
            assert a[key] == pytest.approx(b[key] * kk, rel=1e-12), key
        assert a["gradient"] == b["gradient"]
