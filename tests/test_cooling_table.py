"""The measured cooling table: its loader, and the measurement behind it checked against closed forms.

The closed form (tests/test_cooling.py derives each factor): in a homogeneous cooling state of disks,
zeta = sqrt(pi) (1 - r^2) n chi sqrt(T) x (1 + 3 a2 / 16), with Henderson's chi (D. Henderson, Mol. Phys.
30, 971 (1975)), a2 of van Noije & Ernst (Granular Matter 1, 57 (1998)), and the box's collision rate
lower by the wall layer's factor.  The collision rate alone carries (1 - a2/16), the energy lost per
collision (1 + 3 a2/16) / (1 - a2/16).  Tolerances: 3 standard errors of the seeds' means, measured.
"""

import json
import math

import numpy as np
import pytest

from granlmp.analysis.theory import cooling_measured, eos
from granlmp.errors import InputError, RunDirRefused
from granlmp.workflows import cooling_table as ct

R = 0.95


def _seeds(phi, n, seeds, first=1, restitution=R):
    return [ct.measure_seed(phi, n, restitution, s, equilibration=10.0) for s in range(first, first + seeds)]


def _mean_sem(values):
    values = np.asarray(values, dtype=float)
    return values.mean(), values.std(ddof=1) / math.sqrt(len(values))


def test_the_corrections_at_the_campaigns_parameters():
    # a2(0.95) = 16 x 0.05 x (1 - 2 x 0.9025) / (57 - 23.75 + 30 x 0.9025 x 0.05) = -0.644 / 34.60
    assert ct.hcs_a2(R) == pytest.approx(-0.644 / 34.60375, rel=1e-12)
    assert ct.a2_factor(R) == pytest.approx(1.0 - 3.0 * 0.644 / 34.60375 / 16.0, rel=1e-12)
    # the same closed forms as tests/test_cooling.py's (its values: a2(0.9) = -0.0269, the wall factor at 125 d)
    assert ct.hcs_a2(0.9) == pytest.approx(-0.0269, abs=1e-4) and ct.hcs_a2(1.0) == 0.0
    assert ct.wall_factor(125.0, 125.0) == pytest.approx(1.0 - 492.0 / 15376.0 / math.pi)
    assert (ct.side_of(1000, 0.05) - 1.0) ** 2 * 0.05 == pytest.approx(math.pi * 1000 / 4.0)


def test_a_short_seeded_measurement_at_low_density_matches_the_closed_form():
    # area fraction 0.05, N = 2000 (side 178, 2 shear-instability lengths), 8 seeds, about 7 collisions
    # per disk each: the standard errors of the means are about 0.4% (chi) and 0.3% (loss per collision)
    phi, n = 0.05, 2000
    runs = _seeds(phi, n, 8)
    phi_bulk = np.mean([r["bulk_area_fraction"] for r in runs])
    chi, a2 = eos.henderson_contact_value(phi_bulk), ct.hcs_a2(R)
    for q, expected in (("bulk_chi", chi * ct.a2_factor(R)), ("bulk_collision_factor", chi * (1.0 - a2 / 16.0)),
                        ("peculiar_loss_factor", (1.0 + 3.0 * a2 / 16.0) / (1.0 - a2 / 16.0)),
                        ("elastic_collision_factor", chi)):
        mean, sem = _mean_sem([r[q] for r in runs])
        assert sem < 0.006 * mean, (q, sem)
        assert mean == pytest.approx(expected, abs=3.0 * sem), (q, mean, sem, expected)
    # the whole box, over the uniform wall layer's factor, at the nominal n and with the flow's energy in
    # T (flow_share, measured: 0.25%): the same closed form within 3 errors and the flow's share
    wall = ct.wall_factor(runs[0]["side"], runs[0]["side"])
    flow = np.mean([r["flow_share"] for r in runs])
    assert 0.0 < flow < 0.01
    for q in ("chi_dissipation", "chi_haff_fit"):
        mean, sem = _mean_sem([r[q] / wall for r in runs])
        expected = eos.henderson_contact_value(phi) * ct.a2_factor(R)
        assert mean == pytest.approx(expected, abs=3.0 * sem + flow * expected), (q, mean, sem, expected)
    # the run covered what it was asked to: ln T down by about 0.7, no more than a few TC collisions
    assert np.mean([r["log_temperature_drop"] for r in runs]) == pytest.approx(-0.7, abs=0.1)
    assert sum(r["tc_collisions"] for r in runs) <= 8


def test_the_two_estimators_agree_seed_by_seed():
    # the dissipated energy and the fit of Haff's law to T(t) read the same run; their paired difference
    # scatters less than either, and its mean is within 3 of its standard errors of zero (area fraction
    # 0.3, N = 500, 16 seeds)
    runs = _seeds(0.3, 500, 16, first=101)
    diff_mean, diff_sem = _mean_sem([r["chi_dissipation"] - r["chi_haff_fit"] for r in runs])
    _, chi_sem = _mean_sem([r["chi_dissipation"] for r in runs])
    assert abs(diff_mean) < 3.0 * diff_sem, (diff_mean, diff_sem)
    assert diff_sem < chi_sem


def test_the_bulk_collision_rate_of_an_elastic_gas_is_its_contact_value():
    # at r = 1 (equilibrium) a disk collides 2 n chi sqrt(pi T) times per unit time exactly; at area fraction
    # 0.3 Henderson's chi is within 0.5% of the hard-disk EOS (the 0.5% allowed beside 3 standard errors:
    # the EOS's own error there, not this measurement's); N = 1000 (side 58), 4 seeds, bulk 5 d from the walls
    runs = _seeds(0.3, 1000, 4, first=201, restitution=1.0)
    phi_bulk = np.mean([r["bulk_area_fraction"] for r in runs])
    for q in ("bulk_collision_factor", "elastic_collision_factor"):
        mean, sem = _mean_sem([r[q] for r in runs])
        assert mean == pytest.approx(eos.henderson_contact_value(phi_bulk), abs=3.0 * sem + 0.005 * mean), (q, mean, sem)
    # the walls hold more than their share: the bulk is below the nominal area fraction
    assert phi_bulk < 0.3
    # and there is no flow in equilibrium: the peculiar temperature's estimator is unbiased
    mean, sem = _mean_sem([r["flow_share"] for r in runs])
    assert abs(mean) < 3.0 * sem + 1e-4, (mean, sem)
    assert all(math.isnan(r["chi_dissipation"]) and math.isnan(r["loss_factor"]) for r in runs)


def test_seeds_are_set_one_seed_one_result():
    one, again, other = (ct.measure_seed(0.2, 300, R, s, equilibration=5.0) for s in (7, 7, 8))
    for q in ct.QUANTITIES:
        assert one[q] == again[q], q
        assert one[q] != other[q] or q == "bulk_area_fraction", q


TINY = dict(ct.SETTINGS, n_particles=300, seeds=2, equilibration=5.0, samples=10, margin=3.0)


def test_points_are_written_one_file_each_reused_and_foreign_files_kept(tmp_path, monkeypatch):
    rows = ct.run_points(tmp_path, [0.1], TINY)
    path = ct.point_path(tmp_path, 0.1)
    assert json.loads(path.read_text())["row"] == rows[0]
    # a second campaign measures nothing: the point is read back
    monkeypatch.setattr(ct, "measure_point", lambda *a, **k: pytest.fail("measured again"))
    assert ct.run_points(tmp_path, [0.1], TINY) == rows
    with pytest.raises(RunDirRefused, match="other settings"):
        ct.run_points(tmp_path, [0.1], dict(TINY, seeds=3))
    foreign = ct.point_path(tmp_path, 0.2)
    foreign.write_text("my notes\n")
    with pytest.raises(RunDirRefused, match="not a point file"):
        ct.run_points(tmp_path, [0.2], TINY)
    assert foreign.read_text() == "my notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["point_phi0.100.json", "point_phi0.200.json"]


def _tiny_table(tmp_path):
    rows = []
    for k, phi in enumerate((0.1, 0.2, 0.3)):
        row = {c: 1.0 + 0.1 * k for c in cooling_measured.COLUMNS}
        row.update(area_fraction=phi, restitution=R, n_particles=300, seeds=2, a2_factor=1.0,
                   enskog_henderson=float(eos.henderson_contact_value(phi)))
        rows.append(row)
    path = tmp_path / "table.csv"
    ct.write_table(rows, path, "a test table\ncommit: none")
    return path


def test_the_table_round_trips_and_interpolates_with_its_error(tmp_path):
    path = _tiny_table(tmp_path)
    table = cooling_measured.read_table(path)
    assert table.provenance == ("a test table", "commit: none")
    assert list(table.area_fraction) == [0.1, 0.2, 0.3]
    chi, err = cooling_measured.effective_chi([0.1, 0.25], path, with_error=True)
    assert chi[0] == pytest.approx(1.0) and err[1] == pytest.approx(1.15)
    assert 1.1 < chi[1] < 1.2  # monotone between its neighbours
    with pytest.raises(InputError, match=r"area_fraction: 0.35 outside .*allowed \[0.1000, 0.3000\]"):
        cooling_measured.effective_chi(0.35, path)


@pytest.mark.parametrize("edit, message", [
    (lambda lines: lines[:2] + [lines[2].replace("effective_chi,", "chi,", 1)] + lines[3:], "not a measured cooling"),
    (lambda lines: lines[:3] + [lines[3].replace("1.0,", "nan,", 1)] + lines[4:], "not a finite number"),
    (lambda lines: lines[:3] + [lines[3].replace(",1.0,", ",-1.0,", 1)] + lines[4:], "allowed > 0"),
    (lambda lines: lines[:4] + [lines[4].replace("0.2,", "0.1,", 1)] + lines[5:], "area_fraction: 0.1 appears twice"),
    (lambda lines: lines[:4] + [lines[4].replace("0.2,", "0.95,", 1)] + lines[5:], "area_fraction: 0.95; allowed"),
    (lambda lines: lines[:4] + [",".join(lines[4].split(",")[:-2] + ["1", "1.2"])] + lines[5:],
     "line 5, column seeds: 1.0; allowed an integer >= 2"),
    (lambda lines: lines[:4] + [lines[4].replace("0.2,", "x,", 1)] + lines[5:], "not a number"),
    (lambda lines: lines[:4] + [lines[4] + ",1.0"] + lines[5:], "cells; allowed"),
    (lambda lines: lines[:4], "1 rows; allowed >= 2"),
])
def test_the_loader_rejects_a_bad_file_in_one_line(tmp_path, edit, message):
    path = _tiny_table(tmp_path)
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")
    with pytest.raises(InputError, match=message) as err:
        cooling_measured.read_table(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_the_campaigns_table_is_complete_and_every_value_checked():
    table = cooling_measured.read_table()
    assert len(table.area_fraction) == len(ct.AREA_FRACTIONS)
    assert np.allclose(table.nominal_area_fraction, ct.AREA_FRACTIONS)
    assert np.all(table.area_fraction < table.nominal_area_fraction)  # the walls hold more than their share
    assert set(table.seeds) == {ct.SETTINGS["seeds"]} and set(table.restitution) == {ct.SETTINGS["restitution"]}
    # the whole box's two estimators agree within 0.3% at every point (measured: at most 0.23%, up to 4 paired
    # errors at phi >= 0.5, where the Haff fit weighs the drift of chi over the window differently)
    assert np.all(np.abs(table.estimator_difference / table.chi_dissipation) < 0.003)
    # the table's value, the bulk's, over the same bulk's equilibrium chi x a2: within 1% at every point
    assert np.all(np.abs(table.ratio_elastic - 1.0) < 0.01)
    with pytest.raises(InputError, match="area_fraction"):
        cooling_measured.effective_chi(0.7)


def test_only_with_an_unknown_point_is_refused_in_one_line(capsys, tmp_path):
    assert ct.main(["--out", str(tmp_path / "c"), "--only", "0.33", "--table", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--only: 0.33; allowed" in err
    assert not (tmp_path / "t.csv").exists() and not (tmp_path / "c").exists()
    # a file in --out that the campaign did not write: refused in one line, exit 3, the file kept
    (tmp_path / "c").mkdir()
    ct.point_path(tmp_path / "c", 0.05).write_text("{}")
    assert ct.main(["--out", str(tmp_path / "c"), "--only", "0.05", "--table", str(tmp_path / "t.csv")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a point file" in err and not (tmp_path / "t.csv").exists()
    assert ct.point_path(tmp_path / "c", 0.05).read_text() == "{}"


@pytest.mark.slow
def test_the_campaigns_low_density_point_matches_the_closed_form():
    # the campaign's own measurement at area fraction 0.05 with a quarter of its seeds (8): the bulk's
    # effective chi and the whole box's two estimators against Henderson x a2, each within 3 errors
    row = ct.measure_point(0.05, dict(ct.SETTINGS, seeds=8))
    for q, phi in (("bulk_chi", row["area_fraction"]), ("chi_dissipation", 0.05), ("chi_haff_fit", 0.05)):
        expected = eos.henderson_contact_value(phi) * ct.a2_factor(R)
        assert row[q] == pytest.approx(expected, abs=3.0 * row[q + "_err"]), (q, row[q], row[q + "_err"])


def test_the_tables_theory_columns_are_todays():
    """The table's Enskog columns (and the ratio to the measured one) are those of the EOS table shipped
    beside it: computed when the table is written, not stored in the point files, so a remade EOS table
    needs only ``python -m granlmp.workflows.cooling_table --out DIR`` (no new runs)."""
    from granlmp.analysis.theory import eos_measured

    t = cooling_measured.read_table()
    today = eos_measured.contact_value(t.area_fraction) * t.a2_factor
    assert np.allclose(t.enskog_measured, today, rtol=1e-9)
    assert np.allclose(t.ratio_measured, t.effective_chi / today, rtol=1e-9)
