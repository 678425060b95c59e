"""Equations of state against exact virial coefficients and published values.

External references: exact B3/B2^2 = 4/3 - sqrt(3)/pi (Tonks 1936), B4/B2^3 = 0.5322318
(Kratky, J. Stat. Phys. 15, 399 (1976)); the hexatic-fluid coexistence pressure of hard
disks beta P sigma^2 = 9.185 (Bernard & Krauth, Phys. Rev. Lett. 107, 155704 (2011));
the paper's statement that Tonks' formula and eq. pressgen differ by < 1.3%; Liu's fluid EOS fitted to
the hard-disk MD pressures (arXiv:2010.10624 (2020)) for the measured table at 0.54-0.67.
"""

import csv
import math

import numpy as np
import pytest

from granlmp.analysis.theory import eos


def _series(fn, order=4):
    """Taylor coefficients of Z(phi) at 0 by a least-squares polynomial on [0, 0.02] (~1e-4 accurate)."""
    phi = np.linspace(0.0, 0.02, 200)
    return np.polynomial.polynomial.polyfit(phi, fn(phi), order + 2)[: order + 1]


EXACT = [1.0, 2.0, 4 * eos.VIRIAL_REDUCED[3], 8 * eos.VIRIAL_REDUCED[4]]


def test_exact_virial_numbers():
    assert EXACT[2] == pytest.approx(16 / 3 - 4 * math.sqrt(3) / math.pi) and EXACT[2] == pytest.approx(3.12802, abs=1e-5)


@pytest.mark.parametrize("fn", [eos.henderson_compressibility, eos.luding_compressibility])
def test_virial_coefficients(fn):
    """Henderson's series 1 + 2 phi + 3.125 phi^2 + 4.25 phi^3: within 0.1% / 0.3% of exact."""
    c = _series(fn)
    assert c[0] == pytest.approx(1.0, abs=1e-9)
    assert c[1] == pytest.approx(2.0, rel=1e-4)
    assert c[2] == pytest.approx(EXACT[2], rel=2e-3)
    assert c[3] == pytest.approx(EXACT[3], rel=1e-2)


def test_tonks_virial_and_pressgen_comparison():
    """Tonks' numerator carries the exact B2, B3 (to the 3 decimals quoted); the paper's 1.3% claim holds."""
    phic = eos.AREA_FRACTION_CLOSE
    assert 1.814 == pytest.approx(2 * phic, abs=1e-3)
    assert 2.573 == pytest.approx(EXACT[2] * phic ** 2, abs=1e-3)
    y = np.linspace(1e-6, 1 - 1e-9, 400_001)
    diff = np.abs(eos.tonks_compressibility(y) / eos.pressgen_compressibility(y) - 1)
    assert diff.max() < 0.0131  # 1.305% at y = 0.186: "less than 1.3%" to the paper's rounding
    # both diverge as 2/(1 - y) at close packing
    assert eos.tonks_compressibility(1 - 1e-9) * 1e-9 == pytest.approx(2.0, rel=1e-3)


def test_pressgen_limits():
    """Ideal gas at y -> 0, free volume P = 2 rho^2 T/(rho_c - rho) at y -> 1 (eqs. pressld, presshd)."""
    assert eos.pressgen_compressibility(1e-9) == pytest.approx(1.0, abs=1e-8)
    y = 1 - 1e-8
    assert eos.pressgen_compressibility(y) == pytest.approx(2 * y / (1 - y), rel=1e-7)
    assert np.isinf(eos.pressgen_compressibility(1.0))


def test_henderson_contact_value_consistent():
    phi = np.linspace(0, 0.8, 9)
    np.testing.assert_allclose(1 + 2 * phi * eos.henderson_contact_value(phi), eos.henderson_compressibility(phi),
                               rtol=1e-14)


def test_luding_fluid_and_solid():
    """Luding = Henderson within 1% below phi = 0.5; near the hexatic transition beta P sigma^2
    within 5% of Bernard & Krauth's 9.185; free-volume divergence 2/(1 - phi/phi_c) at close packing."""
    phi = np.linspace(0.01, 0.5, 50)
    np.testing.assert_allclose(eos.luding_compressibility(phi), eos.henderson_compressibility(phi), rtol=1e-2)
    for p in (0.70, 0.716):
        beta_p = eos.luding_compressibility(p) * 4 * p / math.pi
        assert beta_p == pytest.approx(9.185, rel=0.05)
    gap = 1e-6
    p = eos.AREA_FRACTION_CLOSE * (1 - gap)
    assert eos.luding_compressibility(p) * gap == pytest.approx(2.0, rel=1e-3)


@pytest.mark.parametrize("name", sorted(eos.EOS_BY_NAME))
def test_compressibility_of_z_matches(name):
    eps = np.logspace(-3, 3, 13)
    np.testing.assert_allclose(eos.compressibility_of_z(name, eps), eos.compressibility(name, 1 / (1 + eps)),
                               rtol=1e-10)


def test_temperature_pressure_roundtrip():
    y = np.array([0.1, 0.5, 0.9])
    p = eos.pressure_from_temperature(0.7, y, "tonks")
    np.testing.assert_allclose(eos.temperature_from_pressure(p, y, "tonks"), 0.7)
    # pressgen: T = P z (z - 1)/(rho_c (z + 1))
    z = 1 / y
    np.testing.assert_allclose(eos.temperature_from_pressure(1.0, y), z * (z - 1) / (eos.RHO_CLOSE * (z + 1)))
    with pytest.raises(ValueError):
        eos.compressibility("ideal", 0.1)


# ----------------------------------------------------------------------------- the measured EOS
#: Reduced virial coefficients of hard disks B_k / B_2^(k-1), k = 2..10: Clisby & McCoy, "Ninth and tenth
#: order virial coefficients for hard spheres in D dimensions", J. Stat. Phys. 122, 15 (2006), Table 1
#: (B3 and B4 exact; B5..B10 Monte Carlo, errors in the last digit below 1e-6).  Z = sum_k b_k (2 phi)^(k-1).
CLISBY_MCCOY = (1.0, 0.782004, 0.53223180, 0.33355604, 0.1988425, 0.1148728, 0.0649930, 0.0362193, 0.0199537)


def clisby_mccoy_compressibility(phi):
    """The virial series to B10 (B2 rho = 2 phi); the next terms add ~1e-4 at phi = 0.3 (B11 ~ 0.011: 7e-5)."""
    return 1.0 + sum(b * (2.0 * phi) ** (k + 1) for k, b in enumerate(CLISBY_MCCOY))


def _table():
    from granlmp.analysis.theory import eos_measured

    return eos_measured, eos_measured.read_table()


def test_clisby_mccoy_series_is_henderson_at_low_density():
    """The series as transcribed: its first terms are the exact B3, B4, and at phi = 0.3 it is within
    0.05% of Henderson's EOS (accurate there to ~0.1%) and 2.0773 at phi = 0.3023."""
    assert CLISBY_MCCOY[1] == pytest.approx(eos.VIRIAL_REDUCED[3], abs=1e-6)
    assert CLISBY_MCCOY[2] == pytest.approx(eos.VIRIAL_REDUCED[4], abs=1e-7)
    assert clisby_mccoy_compressibility(0.3) == pytest.approx(eos.henderson_compressibility(0.3), rel=5e-4)


def test_measured_eos_within_half_a_percent_of_clisby_mccoy_at_phi_0_3():
    """The check of the measurement itself: the exact engine's Z at area fraction ~0.30 (N = 1000, 4000
    time units) against Clisby & McCoy's virial series at the measured bulk area fraction: within 0.5%,
    and within 3 of its errors (the error, Z's and the area fraction's of the 8 d bulk, is under 0.35%)."""
    _, t = _table()
    k = int(np.argmin(np.abs(t.area_fraction - 0.30)))
    phi, phi_err = t.area_fraction[k], t.area_fraction_err[k]
    assert abs(phi - 0.30) < 0.01 and t.converged[k] == 1
    series = clisby_mccoy_compressibility(phi)
    slope = (clisby_mccoy_compressibility(phi + 1e-4) - clisby_mccoy_compressibility(phi - 1e-4)) / 2e-4
    err = math.hypot(t.compressibility_err[k], slope * phi_err)
    assert err / series < 0.0035
    assert abs(t.compressibility[k] / series - 1) < 0.005
    assert abs(t.compressibility[k] - series) < 3 * err


def test_measured_table_covers_the_range_and_names_its_runs():
    """Area fraction 0.50 to 0.85, steps of 0.01 or finer from 0.68 to 0.74, N >= 1000, chi = (Z - 1)/(2 phi),
    every row's scene and seed those of a scene file, the commit and the finite-size caveat in the header."""
    from pathlib import Path

    from granlmp.scene import load_scene

    eos_measured, t = _table()
    phi = t.area_fraction
    assert phi.min() < 0.505 and phi.max() > 0.84
    hexatic = phi[(phi > 0.675) & (phi < 0.745)]
    assert hexatic.min() < 0.685 and hexatic.max() > 0.735 and np.max(np.diff(hexatic)) <= 0.0105
    np.testing.assert_allclose(t.contact_value, (t.compressibility - 1) / (2 * phi), rtol=1e-12)
    assert np.all(t.compressibility_err > 0) and np.all(t.contact_value_err > 0)
    text = eos_measured.TABLE.read_text()
    assert any(line.startswith("# commit: ") for line in text.splitlines())
    assert "Bernard & Krauth" in text and "0.700-0.716" in text
    rows = [line.split(",") for line in text.splitlines() if line and not line.startswith("#")]
    head, rows = rows[0], rows[1:]
    repo = Path(__file__).resolve().parents[1]
    for r in rows:
        scene = load_scene(repo / r[head.index("scene")])
        assert scene.run.seed == int(r[head.index("seed")]) and scene.system.n_particles >= 1000
        assert scene.system.restitution == 1.0


def test_measured_contact_value_interpolates_the_table():
    """The interpolant passes through the measured points above 0.40 (a monotone cubic in beta P), is
    Henderson's below 0.40 (within 0.5% of the measured point at 0.30), is continuous at the table's last
    point (Luding's scaled to meet it), keeps the pressure increasing, and gives Z = 1 + 2 phi chi."""
    eos_measured, t = _table()
    above = t.area_fraction > eos_measured.JOIN_HENDERSON
    np.testing.assert_allclose(eos_measured.contact_value(t.area_fraction[above]), t.contact_value[above], rtol=1e-12)
    k = int(np.argmin(np.abs(t.area_fraction - 0.30)))
    assert eos_measured.contact_value(t.area_fraction[k]) == pytest.approx(t.contact_value[k], rel=0.01)
    grid = np.linspace(0.05, t.area_fraction[-1], 4000)
    assert np.all(np.diff(eos_measured.compressibility(grid) * grid) > 0)  # beta P increases
    low = np.linspace(0.01, 0.4, 40)
    np.testing.assert_allclose(eos_measured.contact_value(low), eos.henderson_contact_value(low), rtol=1e-14)
    top = t.area_fraction[-1]
    assert eos_measured.contact_value(top + 1e-9) == pytest.approx(t.contact_value[-1], rel=1e-6)
    chi, err = eos_measured.contact_value(t.area_fraction, with_error=True)
    # chi's error from beta P's: Z's error alone (the table's adds the area fraction's, up to 4% of it)
    np.testing.assert_allclose(err[above], t.compressibility_err[above] / (2 * t.area_fraction[above]), rtol=1e-12)
    np.testing.assert_allclose(err[above], t.contact_value_err[above], rtol=0.05)
    np.testing.assert_allclose(eos_measured.compressibility(t.area_fraction[above]), t.compressibility[above],
                               rtol=1e-12)


def test_measured_contact_value_in_the_closures():
    """The kinetic closures with contact="measured": in a dilute box (phi < 0.40 everywhere) the profile is
    Henderson's to the solver's tolerance (the interpolant is Henderson's there)."""
    from granlmp.analysis.theory import hydro

    a = hydro.solve(100, 20.0, 40.0, 0.97, closure="enskog", contact="measured", grid=41)
    b = hydro.solve(100, 20.0, 40.0, 0.97, closure="enskog", contact="henderson", grid=41)
    assert a.success and a.density_ratio.max() * eos.AREA_FRACTION_CLOSE < 0.40
    np.testing.assert_allclose(a.density_ratio, b.density_ratio, rtol=1e-7)


@pytest.mark.slow
def test_paper_closure_with_the_measured_eos():
    """eos="measured" in the paper closure (~10 s): a normalised profile reaching area fraction 0.45, within
    2% of the same closure with Luding's EOS (the two Z differ by under 1% below 0.55)."""
    from granlmp.analysis.theory import eos_measured, hydro

    c = hydro.solve(100, 10.0, 20.0, 0.99, eos="measured", grid=41)
    d = hydro.solve(100, 10.0, 20.0, 0.99, eos="luding", grid=41)
    assert c.success and abs(c.normalisation_error) < 1e-9
    # the profile against the quadrature of the first integral (no ODE solver): measured 1.6e-6, the
    # quadrature's 4001 points linearly interpolated
    q = hydro.solve_quadrature(100, 10.0, 20.0, 0.99, eos="measured")
    order = np.argsort(q.x)
    assert np.max(np.abs(c.z / np.interp(c.x, q.x[order], q.z[order]) - 1)) < 1e-5
    # the residual is small (measured median 2.3e-7) except at the EOS's kink, the C1 join to Henderson's
    # at 0.40, where the interpolant's flux is off within the step that spans it (measured 4.8e-3 there)
    phi = c.density_ratio * eos.AREA_FRACTION_CLOSE
    assert np.median(c.residual) < 1e-6
    assert np.all(c.residual[np.abs(phi - eos_measured.JOIN_HENDERSON) > 0.01] < 1e-4)
    assert c.density_ratio.max() * eos.AREA_FRACTION_CLOSE > 0.44
    np.testing.assert_allclose(c.density_ratio, d.density_ratio, rtol=0.02)


#: Liu's fluid EOS (H. Liu, arXiv:2010.10624 (2020), eq. 1), fitted to the molecular dynamics pressures of
#: hard disks (Kolafa & Rottner, Mol. Phys. 104, 3435 (2006); Engel et al., PRE 87, 042134 (2013)) to the
#: fluid's end; within 0.1-0.3% of them, so a tolerance of 0.3% of chi is added to the table's error
LIU_ACCURACY = 0.003


def liu_compressibility(phi):
    return (1.0 + phi ** 2 / 8.0 + phi ** 3 / 18.0 - 4.0 * phi ** 4 / 21.0) / (1.0 - phi) ** 2


def test_measured_table_against_published_md_in_the_dense_fluid():
    """Issue 22: at area fraction 0.54-0.67 (the stable fluid) the table's chi within 3 of its errors (with
    Liu's 0.3%) of Liu's MD-fitted EOS.  The table's old 3 d bulk (its density 0.5% low, the walls' depleted
    band counted as bulk) put chi 2.6% high at 0.593: 5 of those errors."""
    _, t = _table()
    dense = (t.area_fraction > 0.54) & (t.area_fraction < 0.67)
    assert dense.sum() >= 4
    phi = t.area_fraction[dense]
    chi_liu = (liu_compressibility(phi) - 1.0) / (2.0 * phi)
    err = np.hypot(t.contact_value_err[dense], LIU_ACCURACY * chi_liu)
    assert np.all(np.abs(t.contact_value[dense] - chi_liu) < 3.0 * err), (t.contact_value[dense] / chi_liu - 1)
    # the cause, as the table records it: in the fluid the 3 d bulk is less dense than the 8 d one
    from granlmp.workflows.eos_table import BULK_MARGIN

    rows = list(csv.DictReader(line for line in _table_lines() if not line.startswith("#")))
    fluid = [r for r in rows if 0.54 < float(r["area_fraction"]) < 0.67]
    assert len(fluid) == dense.sum() and all(float(r["bulk_margin"]) == BULK_MARGIN for r in fluid)
    shift = np.array([float(r["margin3_area_fraction"]) / float(r["area_fraction"]) - 1 for r in fluid])
    assert np.all(shift < 0) and shift.min() < -0.004


def _table_lines():
    from granlmp.analysis.theory import eos_measured

    return eos_measured.TABLE.read_text().splitlines()


def _bulk_chi_run(side: float, seed: int, margin: float, t_eq: float, t_sample: float, dt: float = 0.5):
    """One elastic equilibrium box (N = 1000, thermal wall at T = 1): the bulk's (centres >= ``margin`` from
    every wall at each interval's start) area fraction, collision-rate chi (collisions per disk per unit
    time = 2 n chi sqrt(pi T), exact in equilibrium) and wall chi ((P_mid / (n T) - 1) / (2 phi), P_mid the
    far wall's middle half), each with its error from 10 blocks of the intervals."""
    from granlmp.placement import initial_state
    from granlmp.reference import engine as reference_engine
    from granlmp.reference import params_from_scene
    from granlmp.scene import scene_from_dict

    scene = scene_from_dict({
        "name": "eos_check", "system": {"n_particles": 1000, "length": side, "width": side, "restitution": 1.0},
        "run": {"seed": seed, "equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": False, "velocity_histograms": False, "bins": 4}})
    sim = reference_engine.Simulation(params_from_scene(scene), *initial_state(scene))
    a = sim.kernel_arrays()
    assert sim.advance(t_eq, 10 ** 12) == reference_engine.core.DONE
    rows = []
    for k in range(int(round(t_sample / dt))):
        t0 = t_eq + k * dt
        vx, vy = np.asarray(a["vx"]), np.asarray(a["vy"])
        x = np.asarray(a["rx"]) + vx * (t0 - np.asarray(a["tloc"]))
        y = np.asarray(a["ry"]) + vy * (t0 - np.asarray(a["tloc"]))
        inside = (x >= margin) & (x <= side - margin) & (y >= margin) & (y <= side - margin)
        count0, mom0 = np.array(a["count"]), sim.counters()["momentum_far_wall_mid"]
        assert sim.advance(t0 + dt, 10 ** 12) == reference_engine.core.DONE
        hits = (np.array(a["count"]) - count0)[inside].sum()
        rows.append((inside.sum(), (vx[inside] ** 2 + vy[inside] ** 2).sum(), hits,
                     sim.counters()["momentum_far_wall_mid"] - mom0))
    rows = np.array(rows, dtype=float)
    area = (side - 2 * margin) ** 2

    def estimates(r):
        n = r[:, 0].sum() / (len(r) * area)
        temp = 0.5 * r[:, 1].sum() / r[:, 0].sum()
        phi = math.pi * n / 4.0
        chi_rate = r[:, 2].sum() / r[:, 0].sum() / dt / (2.0 * n * math.sqrt(math.pi * temp))
        z = r[:, 3].sum() / (0.5 * side * dt * len(r)) / (n * temp)
        return phi, chi_rate, (z - 1.0) / (2.0 * phi)

    blocks = np.array([estimates(b) for b in np.array_split(rows, 10)])
    return np.array(estimates(rows)), blocks.std(axis=0, ddof=1) / math.sqrt(10)


def test_measured_table_is_the_bulk_collision_rate_chi_at_0_6():
    """Issue 22, on the engine (~5 s): in the table's own box at area fraction ~0.60 (N = 1000, a seed that
    is not the table's), the bulk's collision-rate chi (the same g(sigma+) as the virial's) and the far wall's
    chi agree with each other, and with the table's chi at the bulk's area fraction, within 3 of their
    combined errors, with the bulk of granlmp.workflows.eos_table (centres >= BULK_MARGIN from every wall).
    The old 3 d bulk's table was 2.4% above the collision-rate chi (the cooling table's N = 8000 boxes)."""
    from granlmp.analysis.theory import eos_measured
    from granlmp.scene import load_scene
    from granlmp.workflows.eos_table import BULK_MARGIN, SCENES

    side = load_scene(SCENES / "phi0.600.toml").system.length
    (phi, chi_rate, chi_wall), (phi_err, rate_err, wall_err) = _bulk_chi_run(side, 9104, BULK_MARGIN, 100.0, 400.0)
    assert abs(phi - 0.596) < 0.005 and rate_err / chi_rate < 0.005
    table, table_err = (float(v) for v in eos_measured.contact_value(phi, with_error=True))
    slope = float(eos_measured.contact_value(phi + 1e-4) - eos_measured.contact_value(phi - 1e-4)) / 2e-4
    assert abs(chi_wall - chi_rate) < 3.0 * math.hypot(wall_err, rate_err)
    assert abs(chi_rate - table) < 3.0 * math.hypot(rate_err, table_err, slope * phi_err), (chi_rate, table)
