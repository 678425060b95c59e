"""Issue 27's remaining items: tradeoff.png redrawn (numbered points, no overlapping labels), freud's
psi_6 against the hand-written one on recorded frames, one trajectory name for both engines, and
the library replacements (tomli-w, pandas) against today's output."""

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from granlmp.analysis.stats.sequential import Candidate, Estimate
from granlmp.workflows import tradeoff_figure as tf
from test_figures import pixels, png_checked


# ----------------------------------------------------------------------------- tradeoff.png
def _estimate(d, half, tol):
    return Estimate(d, half / 1.645, 10.0, d - half, d + half, tol, "within" if abs(d) + half < tol else "outside",
                    False, 4)


def _answer(n=9, quantities=("density_tilt", "temperature", "pressure_far_wall"), seed=4):
    """An Answer-like search: ``n`` candidates, half of them crowded at one cost and |D| (the labels
    that overlapped before), the third cheapest chosen."""
    rng = np.random.default_rng(seed)
    tols = {q: t for q, t in zip(quantities, (0.03, 0.05, 0.02, 0.04))}
    cands, settings = {}, {}
    for i in range(n):
        crowd = i % 2 == 0
        cost = 2.0 * (1 + 0.01 * i) if crowd else 1.0 * 1.6 ** i
        est = {q: _estimate(0.01 * (1 + 0.02 * i) if crowd else rng.uniform(-0.06, 0.06), 0.005 + 0.01 * rng.random(),
                            t) for q, t in tols.items()}
        name = f"lammps_hooke_k1e5_s{5 + i}"
        cands[name] = Candidate(name, cost, runs={0: {}}, looks=1, estimates=est)
        settings[name] = SimpleNamespace(spec=f"hooke:1e5:{5 + i}")
    order = sorted(cands.values(), key=lambda c: c.cost)
    search = SimpleNamespace(candidates=cands, by_cost=lambda: order)
    decision = SimpleNamespace(answer="certified", chosen=order[2].name)
    return SimpleNamespace(search=search, decision=decision, settings=settings, tolerances=tols)


def _numbers(fig):
    """Per visible panel, the number annotations' boxes in display pixels."""
    fig.draw_without_rendering()
    out = []
    for ax in fig.axes:
        if ax.get_visible():
            out.append([t.get_bbox_patch().get_window_extent() for t in ax.texts if t.get_text().isdigit()])
    return out


def test_pareto_figure_numbers_do_not_overlap(tmp_path):
    """The answer's tradeoff.png: one panel per quantity on a 2-column grid (the fourth cell hidden),
    the PNG at its figure size with ink on it, every candidate numbered once per panel with no two
    numbers' circles overlapping although five candidates sit within 2% of one cost and |D|, and the
    legend table naming each setting with its cost and the chosen one."""
    a = _answer()
    fig = tf.pareto_figure(a)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 3 and sum(not ax.get_visible() for ax in fig.axes) == 1
    assert [ax.get_title().split(" (")[0] for ax in panels] == [tf._name(q) for q in a.tolerances]
    boxes = _numbers(fig)
    for panel in boxes:
        assert len(panel) == 9
        for b1, b2 in itertools.combinations(panel, 2):
            assert not b1.overlaps(b2), (b1, b2)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    chosen = a.search.by_cost()[2]
    assert f"{a.settings[chosen.name].spec}, {chosen.cost:.3g} s (chosen)" in texts
    assert sum("(chosen)" in t for t in texts) == 1 and "Pareto front" in texts
    size = fig.get_size_inches()
    png_checked(tf.save_figure(fig, tmp_path / "tradeoff.png"), pixels(size))
    assert tuple(size) == (2 * tf.PANEL[0] + 2.6, 2 * tf.PANEL[1])


def _grid_rows():
    rows = [{"key": "reference", "engine": "reference", "status": "complete", "wall_time_s": 30.0}]
    for i, (model, k, s) in enumerate([("hooke", 1e5, 5), ("hooke", 1e5, 50), ("hooke", 1e5, 15), ("hertz", 1e6, 15),
                                       ("hertz", 1e5, 5)]):
        row = {"key": f"k{i}", "engine": "lammps", "status": "complete", "wall_time_s": [1.0, 1.02, 3.0, 9.0, 1.01][i],
               "normal_model": model, "stiffness": k, "steps_per_contact": s}
        for q in tf.QUANTITIES:
            d = 0.02 if i in (0, 1, 4) else 0.004 * (i + 1)
            row.update({f"{q}_D": d, f"{q}_D_lo": d - 0.01, f"{q}_D_hi": d + 0.01})
        rows.append(row)
    rows.append({"key": "k9", "engine": "lammps", "status": "refused", "wall_time_s": math.nan,
                 "normal_model": "hooke", "stiffness": 1e3, "steps_per_contact": 5})
    return rows


def test_grid_figure_marks_the_default_and_keeps_labels_apart(tmp_path):
    """The fixed grid's tradeoff.png: the completed settings cheapest first (the refused one left
    out), the default (hooke:1e5:15) ringed, validate's tolerances as the bands (the density's D is
    its tilt: 3%), three crowded settings (1e5/5, 1e5/50, hertz 1e5/5 within 2% in cost, one |D|)
    numbered apart, and the PNG sane."""
    points, default = tf.grid_points(_grid_rows())
    assert [p.cost for p in points] == [1.0, 1.01, 1.02, 3.0, 9.0]
    assert points[default].label == tf.DEFAULT_SETTING.spec == "hooke:1e5:15"
    assert tf.GRID_TOLERANCES["density_ratio"] == 0.03
    assert points[0].spans["temperature"] == pytest.approx((0.02, 0.01, 0.03))
    assert points[3].spans["temperature"] == pytest.approx((0.012, 0.002, 0.022))
    assert tf._abs_span(-0.01, 0.004, 0.014) == (0.004, 0.0, 0.014)  # 0 inside the interval: |D| can be 0
    fig = tf.grid_pareto(_grid_rows())
    for panel in _numbers(fig):
        assert len(panel) == 5
        assert not any(b1.overlaps(b2) for b1, b2 in itertools.combinations(panel, 2))
    assert "hooke:1e5:15, 3 s (the default)" in [t.get_text() for t in fig.legends[0].get_texts()]
    png_checked(tf.save_figure(fig, tmp_path / "tradeoff.png"), pixels((2 * tf.PANEL[0] + 2.6, 2 * tf.PANEL[1])))


# ----------------------------------------------------------------------------- psi_6: freud against today's
#: |psi_6(freud) - psi_6(float64 sum)| allowed: freud computes in float32, so a bond's angle is off by
#: about eps32 |x| / |bond| <= 6e-8 * 8 / 0.9 ~ 5e-7 (positions centred in the box) and its 6-fold phase by
#: 6x that, 3e-6; measured largest on these frames 2.1e-6, so 2e-5 leaves a factor ~10
FLOAT32_PSI6 = 2e-5


def _psi6_freud(pos, cutoff):
    """freud's psi_6 (freud.order.Hexatic, k = 6, unweighted, in an open box around the disks; freud's NaN
    for a disk with no neighbour as 0), the field's standard, against which ours is checked."""
    import freud

    low, high = pos.min(axis=0), pos.max(axis=0)
    span = high - low + 4 * cutoff  # no bond reaches across: the box is open
    box = freud.box.Box(span[0], span[1], is2D=True)
    box.periodic = False
    points = np.zeros((len(pos), 3), dtype=np.float32)
    points[:, :2] = pos - 0.5 * (low + high)
    hexatic = freud.order.Hexatic(k=6)
    hexatic.compute((box, points), neighbors={"r_max": float(cutoff), "exclude_ii": True})
    psi = np.asarray(hexatic.particle_order, dtype=complex)
    return np.where(np.isfinite(psi), psi, 0.0)


@pytest.fixture(scope="module")
def exact_run(tmp_path_factory):
    """An exact run: 120 disks at area fraction 0.59, r = 0.8, t = 0..5, a frame every time unit
    (the start lattice, then a heated, clustering fluid): about 3 s."""
    import granlmp
    from granlmp.scene import scene_from_dict

    scene = scene_from_dict({"name": "psi6", "system": {"n_particles": 120, "length": 16.0, "width": 10.0,
                                                        "restitution": 0.8},
                             "run": {"equilibration_time": 1.0, "sampling_time": 4.0, "blocks": 2, "seed": 3},
                             "measure": {"bins": 4, "trajectory_interval": 1.0}})
    return granlmp.run(scene, engine="reference", out=tmp_path_factory.mktemp("psi6") / "run")


@pytest.fixture(scope="module")
def recorded_frames(exact_run):
    """The positions of the exact run's 6 recorded frames."""
    from granlmp.analysis.measure.frames import frames_from_lammps_dump, scan_lammps_dump

    dump = exact_run.path / "trajectory.lammpstrj"
    return [f.positions for f in frames_from_lammps_dump(dump, 16.0, 10.0, 1.0, n_frames=len(scan_lammps_dump(dump).steps))]


def test_freud_psi6_matches_todays_on_recorded_frames(recorded_frames):
    """local_psi6 (our float64 sum) equals freud.order.Hexatic (k = 6, open box) on every
    disk of each of the 6 recorded frames to FLOAT32_PSI6, at the default cutoff and at 1.2 d, and so
    does the profile built on it; the frames are not trivial (the fluid's mean |psi_6| is 0.5-0.7,
    below the start lattice's 1)."""
    from granlmp.analysis.measure.order import PSI6_CUTOFF, local_psi6, psi6_profile

    assert len(recorded_frames) == 6
    worst = 0.0
    for cutoff in (PSI6_CUTOFF, 1.2):
        for pos in recorded_frames:
            ours, today = local_psi6(pos, cutoff), _psi6_freud(pos, cutoff)
            assert ours.shape == (120,) and ours.dtype == complex
            worst = max(worst, float(np.max(np.abs(ours - today))))
    assert worst < FLOAT32_PSI6, f"largest |difference| {worst:.2e}"
    fluid = [float(np.mean(np.abs(_psi6_freud(p, PSI6_CUTOFF)))) for p in recorded_frames[1:]]
    assert all(0.4 < m < 0.8 for m in fluid), fluid
    prof = psi6_profile(recorded_frames, np.linspace(0, 16, 5))
    loc = [np.bincount(np.digitize(p[:, 0], np.linspace(0, 16, 5)) - 1, np.abs(_psi6_freud(p, PSI6_CUTOFF)),
                       minlength=4) / np.bincount(np.digitize(p[:, 0], np.linspace(0, 16, 5)) - 1, minlength=4)
           for p in recorded_frames]
    np.testing.assert_allclose(prof.local, np.mean(loc, axis=0), atol=FLOAT32_PSI6)


def test_freud_psi6_lone_disk_is_zero():
    """A disk without a neighbour has psi_6 = 0 in ours, as freud's NaN taken as 0."""
    from granlmp.analysis.measure.order import local_psi6

    pos = np.array([[0.0, 0.0], [1.0, 0.0], [30.0, 30.0]])
    np.testing.assert_allclose(local_psi6(pos), _psi6_freud(pos, 1.4), atol=FLOAT32_PSI6)
    assert local_psi6(pos)[2] == 0


# ----------------------------------------------------------------------------- libraries kept, and why
def _bundled_scenes():
    from pathlib import Path

    from granlmp.paths import SCENES_DIR
    from granlmp.scene import load_scene

    return [load_scene(p) for p in sorted(Path(SCENES_DIR).rglob("*.toml"))]


def test_toml_writer_against_tomli_w_on_the_bundled_scenes():
    """tomli-w writes the same data as dict_to_toml (tomllib reads both back equal to the scene's
    dict, every key, a Unicode name with a DEL and a control character included) but not the same
    text: it puts every array on several lines, so the SHA-256 of the text (scene_digest, in every
    manifest, checkpoint and cache key) would change for every bundled scene.  That is why
    granlmp.scene keeps its writer; this fails when tomli-w's text comes to match."""
    import tomllib

    import tomli_w  # the test extra installs it (pyproject.toml)
    from granlmp.scene import dict_to_toml

    scenes = _bundled_scenes()
    assert len(scenes) >= 50
    differ = 0
    for sc in scenes:
        d = sc.to_dict()
        ours, theirs = dict_to_toml(d), tomli_w.dumps(d)
        assert tomllib.loads(ours) == d == tomllib.loads(theirs), sc.name
        differ += ours != theirs
    assert differ == len(scenes)
    odd = scenes[0].to_dict() | {"name": "caf\u00e9 \u2603 \x7f \x01 \n \"q\" \\", "description": "\U0001f600"}
    assert tomllib.loads(dict_to_toml(odd)) == odd == tomllib.loads(tomli_w.dumps(odd))


def test_run_lock_does_more_than_filelock(tmp_path):
    """filelock's lock, held elsewhere, times out without saying by whom; the run lock refuses
    naming the holder's pid and host, and takes over a lock whose process is gone, saying so --
    the stale-holder detection that granlmp.rundir keeps its own lock for."""
    import os
    import socket
    import subprocess
    import sys

    import filelock  # the test extra installs it (pyproject.toml)
    from granlmp.errors import RunDirRefused
    from granlmp.rundir import RunLock

    held = filelock.FileLock(tmp_path / "f.lock")
    with held, pytest.raises(filelock.Timeout) as err:
        filelock.FileLock(tmp_path / "f.lock", thread_local=False, is_singleton=False).acquire(timeout=0.05)
    assert str(os.getpid()) not in str(err.value)
    with RunLock(tmp_path / "run.lock"):
        with pytest.raises(RunDirRefused, match=str(os.getpid())):
            RunLock(tmp_path / "run.lock").acquire()
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True,
                          check=True)
    (tmp_path / "run.lock").write_text(f'{{"pid": {int(gone.stdout)}, "host": "{socket.gethostname()}"}}\n')
    lock = RunLock(tmp_path / "run.lock").acquire()
    try:
        assert lock.note and f"pid {int(gone.stdout)} is not running" in lock.note
    finally:
        lock.release()


def test_csv_reader_against_pandas(exact_run, tmp_path):
    """read_csv_columns gives pandas.read_csv's numbers, bit for bit, on a run's profiles.csv and
    timeseries.csv; where a file is damaged it does more: pandas fills a short (truncated) row with
    NaN and renames a repeated column, both silently, where the reader refuses naming the line --
    why granlmp.rundir keeps it."""
    import pandas

    from granlmp.paths import PathError
    from granlmp.rundir import read_csv_columns

    for name in ("profiles.csv", "timeseries.csv"):
        ours, theirs = read_csv_columns(exact_run.path / name), pandas.read_csv(exact_run.path / name)
        assert list(ours) == list(theirs.columns)
        for col in ours:
            np.testing.assert_array_equal(ours[col], theirs[col].to_numpy(float))
    short = tmp_path / "short.csv"
    short.write_text("a,b,c\n1,2,3\n4,5\n")
    assert np.isnan(pandas.read_csv(short)["c"].iloc[1])
    with pytest.raises(PathError, match="line 3 has 2 cells"):
        read_csv_columns(short)
    twice = tmp_path / "twice.csv"
    twice.write_text("a,a\n1,2\n")
    assert list(pandas.read_csv(twice).columns) == ["a", "a.1"]
    with pytest.raises(PathError, match="line 1 is not a header"):
        read_csv_columns(twice)


# ----------------------------------------------------------------------------- one trajectory for both engines
def _frame_times(run_dir, unit):
    from granlmp.analysis.measure.frames import scan_lammps_dump

    return [float(s) * unit for s in scan_lammps_dump(run_dir / "trajectory.lammpstrj").steps]


def test_both_engines_write_trajectory_lammpstrj_on_one_clock(tmp_path):
    """The same scene on both engines: each writes trajectory.lammpstrj (no lammps.lammpstrj), and
    TIMESTEP times the run's unit (summary.json: the exact engine's trajectory_time_unit 1e-3,
    LAMMPS's dt, its ``timestep``) gives the same frame times, t = 0, 1, ..., 8 (to the rounding of
    t/1e-3 and of a float step)."""
    import json

    import granlmp
    from test_lammps_dump import small_scene

    times = {}
    for engine in ("reference", "lammps"):
        out = tmp_path / engine
        granlmp.run(small_scene(), engine=engine, out=out)
        assert (out / "trajectory.lammpstrj").is_file() and not (out / "lammps.lammpstrj").exists()
        summary = json.loads((out / "summary.json").read_text())
        unit = summary.get("trajectory_time_unit") or summary["timestep"]
        times[engine] = _frame_times(out, unit)
    assert times["reference"] == pytest.approx(list(range(9)), abs=1e-9)
    assert times["lammps"] == pytest.approx(times["reference"], abs=1e-9)


@pytest.mark.slow
def test_resumed_run_of_the_older_name_keeps_one_trajectory(tmp_path):
    """A LAMMPS run interrupted while its dump was still lammps.lammpstrj (renamed here as an older
    run would have it), then resumed: the dump is moved to trajectory.lammpstrj and appended to, and
    every file equals the uninterrupted run's, byte for byte."""
    from granlmp.lammps import run_scene
    from test_lammps_resume import assert_same_run, interrupt, resume_scene

    scene = resume_scene(total=12.0)
    run_scene(scene, tmp_path / "whole", quiet=True)
    part = tmp_path / "part"
    interrupt(scene, part, rows=5)
    (part / "trajectory.lammpstrj").rename(part / "lammps.lammpstrj")
    assert run_scene(None, part, resume=True, quiet=True)["status"] == "complete"
    assert not (part / "lammps.lammpstrj").exists()
    assert_same_run(tmp_path / "whole", part)
