"""MDAnalysis reads either engine's dump; granlmp analyse checks a dump against its scene (atoms, time
step, coverage of the sampling window), refuses what does not fit in one line (exit 2), warns on a
partial coverage, and writes a run directory that granlmp fit and granlmp report accept."""

import json
import shutil

import numpy as np
import pytest

import granlmp
import granlmp.runs
from granlmp.analysis.measure.frames import DumpError, frames_from_lammps_dump, scan_lammps_dump
from granlmp.cli import main as cli
from granlmp.lammps import run_scene, time_step
from granlmp.lammps.analyse import analyse_dump
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict
from granlmp.workflows.commands import check_run_for_fit
from granlmp.workflows.report import write_runs_report

#: float32 coordinates of MDAnalysis against the engines' float64 frames: measured 3e-8 relative
FLOAT32 = 1e-6


def small_scene(**measure):
    """20 disks, sampling window t = 2 to 8, a frame every sample interval (1)."""
    return scene_from_dict({"name": "small", "system": {"n_particles": 20, "length": 10.0, "width": 5.0,
                                                        "restitution": 0.9},
                            "run": {"equilibration_time": 2.0, "sampling_time": 6.0, "blocks": 3},
                            "measure": {"bins": 5, "trajectory_interval": 1.0, "velocity_bins": 40, **measure}})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The small scene on both engines (about a second each)."""
    base = tmp_path_factory.mktemp("dumps")
    for engine in ("reference", "lammps"):
        granlmp.run(small_scene(), engine=engine, out=base / engine)
    return base


def frames_of(path):
    """A dump's frames as text, each starting with ITEM: TIMESTEP."""
    return ["ITEM: TIMESTEP\n" + f for f in path.read_text().split("ITEM: TIMESTEP\n") if f]


def analyse(capsys, *argv):
    """granlmp analyse through the command line: (exit status, stderr)."""
    code = cli(["analyse", *map(str, argv)])
    return code, capsys.readouterr().err


def refused(capsys, words, *argv):
    code, err = analyse(capsys, *argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert words in err, err
    return err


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
    dump = tmp_path / "run" / "trajectory.lammpstrj"
    frames = list(frames_from_lammps_dump(dump, 30.0, 15.0, time_step(scene).dt))
    assert len(frames) == 9 and frames[-1].time == 8.0
    assert np.all(frames[-1].positions[:, 0] >= 0.5 - 1e-5)
    cols = analyse_dump(dump, tmp_path / "run" / "scene.toml", tmp_path / "analysed")
    assert granlmp.runs.analyse(dump, scene=tmp_path / "run" / "scene.toml", out=tmp_path / "cli").outcome == "complete"
    assert (tmp_path / "cli" / "profiles.csv").exists()
    engine = RunDir(tmp_path / "run").read_profiles()
    for name in ("density_ratio", "temperature", "temperature_plus", "mean_speed"):
        np.testing.assert_allclose(cols[name], engine[name], rtol=1e-5, err_msg=name)


@pytest.mark.parametrize("engine", ["reference", "lammps"])
def test_either_engines_run_analysed_into_a_run_directory_fit_and_report_accept(runs, tmp_path, capsys, engine):
    """granlmp analyse RUNDIR on each engine's run (the exact engine's trajectory.lammpstrj, steps of
    1e-3; LAMMPS's, steps of its dt; both trajectory.lammpstrj): the engine's profiles to float32 precision,
    and a run directory that granlmp fit's checks and granlmp report take."""
    out = tmp_path / "analysed"
    code, err = analyse(capsys, runs / engine, "--out", out)
    assert code == 0 and err == "", err
    summary = RunDir(out).read_summary()
    assert summary["engine"] == f"{engine}-analysed" and summary["status"] == "complete"
    assert summary["dump_coverage"]["frames"] == 6 and not summary["dump_coverage"]["partial"]
    expected = 1e-3 if engine == "reference" else time_step(small_scene()).dt
    assert summary["dump_time_step"] == pytest.approx(expected, rel=1e-12)
    got, want = RunDir(out).read_profiles(), RunDir(runs / engine).read_profiles()
    for name in ("density_ratio", "temperature", "temperature_plus", "temperature_minus", "mean_speed"):
        ok = np.isfinite(want[name])
        np.testing.assert_allclose(got[name][ok], want[name][ok], rtol=FLOAT32, err_msg=name)
    check_run_for_fit(out)
    write_runs_report([out], tmp_path / "report")
    assert (tmp_path / "report" / "profiles.png").stat().st_size > 0


def test_radius_column_read_by_both_readers(runs, tmp_path):
    """Both engines write the radius column (d/2, as LAMMPS's granular dumps name it); a dump
    without it (an older run's) gives the same frames."""
    with_radius = runs / "reference" / "trajectory.lammpstrj"
    assert "ITEM: ATOMS id type x y z vx vy vz radius" in with_radius.read_text()
    assert "ITEM: ATOMS id type x y z vx vy vz radius" in (runs / "lammps" / "trajectory.lammpstrj").read_text()
    lines = []
    for line in with_radius.read_text().splitlines():
        if line.startswith("ITEM: ATOMS"):
            line = line.removesuffix(" radius")
        elif len(line.split()) == 9:
            line = line.rsplit(" ", 1)[0]
        lines.append(line)
    dump = tmp_path / "trajectory.lammpstrj"
    dump.write_text("\n".join(lines) + "\n")
    index = scan_lammps_dump(with_radius)
    assert index.columns[-1] == "radius" and index.radius == 0.5 and list(index.steps) == list(range(0, 9000, 1000))
    a = list(frames_from_lammps_dump(dump, 10.0, 5.0, 1e-3))
    b = list(frames_from_lammps_dump(with_radius, 10.0, 5.0, 1e-3))
    assert [f.time for f in a] == [f.time for f in b] == [float(k) for k in range(9)]
    np.testing.assert_array_equal(np.array([f.positions for f in a]), np.array([f.positions for f in b]))
    assert granlmp.runs.analyse(with_radius, scene=runs / "reference" / "scene.toml", out=tmp_path / "out").outcome == "complete"


def test_short_dump_accepted_with_a_warning(runs, tmp_path, capsys):
    """A dump that ends at t = 5 of the window 2-8 (the frames of t = 0..5): exit 0, one warning line
    that says what was covered, and the coverage in summary.json."""
    short = tmp_path / "short.lammpstrj"
    short.write_text("".join(frames_of(runs / "lammps" / "trajectory.lammpstrj")[:6]))
    code, err = analyse(capsys, short, "--scene", runs / "lammps" / "scene.toml", "--out", tmp_path / "out")
    assert code == 0, err
    assert err.count("\n") == 1 and "warning" in err
    assert "cover t = 3 to 5 of the sampling window t = 2 to 8 (3 of 6 frames)" in err, err
    coverage = RunDir(tmp_path / "out").read_summary()["dump_coverage"]
    assert coverage["partial"] and coverage["sampled_time"] == 3.0


def test_cut_short_last_frame_is_left_out_with_a_warning(runs, tmp_path, capsys):
    text = (runs / "reference" / "trajectory.lammpstrj").read_text()
    cut = tmp_path / "cut.lammpstrj"
    cut.write_text(text[: len(text) - 200])  # the last frame (t = 8) loses its last atoms
    code, err = analyse(capsys, cut, "--scene", runs / "reference" / "scene.toml", "--out", tmp_path / "out")
    assert code == 0 and "5 of 6 frames, the file cut short" in err, err


def test_dump_of_missing_atoms_refused(runs, tmp_path, capsys):
    """A run that inserted 19 of 20 disks: refused before anything is written."""
    frames = []
    for frame in frames_of(runs / "lammps" / "trajectory.lammpstrj"):
        lines = frame.splitlines()
        lines[3] = "19"
        frames.append("\n".join(lines[:-1]) + "\n")
    dump = tmp_path / "lost.lammpstrj"
    dump.write_text("".join(frames))
    refused(capsys, "frame 1 (step 0) holds 19 atoms, but the scene has system.n_particles = 20",
            dump, "--scene", runs / "lammps" / "scene.toml", "--out", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_dump_without_velocities_refused(runs, tmp_path, capsys):
    lines = []
    for line in (runs / "reference" / "trajectory.lammpstrj").read_text().splitlines():
        if line.startswith("ITEM: ATOMS"):
            line = "ITEM: ATOMS id type x y z"
        elif len(line.split()) == 9:
            line = " ".join(line.split()[:5])
        lines.append(line)
    dump = tmp_path / "positions.lammpstrj"
    dump.write_text("\n".join(lines) + "\n")
    refused(capsys, "no column vx, vy", dump, "--scene", runs / "reference" / "scene.toml", "--out", tmp_path / "o")


@pytest.mark.parametrize("claimed, words", [(21, "claims 21 atoms, but its atom lines end before that"),
                                            (19, "claims 19 atoms, but more atom lines follow them")])
def test_atom_count_off_by_one_refused(runs, tmp_path, capsys, claimed, words):
    text = (runs / "reference" / "trajectory.lammpstrj").read_text()
    dump = tmp_path / "off.lammpstrj"
    dump.write_text(text.replace("ITEM: NUMBER OF ATOMS\n20\n", f"ITEM: NUMBER OF ATOMS\n{claimed}\n", 1))
    refused(capsys, words, dump, "--scene", runs / "reference" / "scene.toml", "--out", tmp_path / "o")


@pytest.mark.parametrize("content, words", [(b"", "empty; expected a LAMMPS text dump"),
                                            (bytes(range(256)) * 8, "not text (binary)"),
                                            (b"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1000000000\n"
                                             b"ITEM: BOX BOUNDS ff ff pp\n0 10\n0 5\n-0.5 0.5\n"
                                             b"ITEM: ATOMS id type x y z vx vy vz\n1 1 1 1 0 0 0 0\n",
                                             "claims 1000000000 atoms of 8 columns, but the file holds only 16 bytes")])
def test_empty_binary_and_oversized_header_refused(runs, tmp_path, capsys, content, words):
    """Checked against the file's size before anything is allocated (1e9 atoms would take 24 GB)."""
    dump = tmp_path / "bad.lammpstrj"
    dump.write_bytes(content)
    refused(capsys, words, dump, "--scene", runs / "reference" / "scene.toml", "--out", tmp_path / "o")
    with pytest.raises(DumpError):
        scan_lammps_dump(dump)


def test_scene_edited_after_the_run_refused(runs, tmp_path, capsys):
    """The LAMMPS run's lammps.log and lammps_command.txt say its dt; a scene.toml whose stiffness
    changed after the run gives another, and is refused, not read with another mapping."""
    run = tmp_path / "run"
    shutil.copytree(runs / "lammps", run)
    edited = small_scene().with_overrides({"lammps.stiffness": 4e5})
    (run / "scene.toml").write_text(edited.to_toml())
    refused(capsys, "but " + str(run / "summary.json") + ": timestep says the run used", run, "--out", tmp_path / "o")
    (run / "summary.json").unlink()
    refused(capsys, "lammps.log: timestep says the run used", run, "--out", tmp_path / "o")
    (run / "lammps.log").unlink()
    refused(capsys, "lammps_command.txt: -var dt, tint says the run used", run, "--out", tmp_path / "o")


def test_dump_of_another_time_step_refused(runs, tmp_path, capsys):
    """A bare dump (no run records beside it) whose step spacing fits neither engine's dt for the scene."""
    dump = tmp_path / "other.lammpstrj"
    dump.write_text((runs / "lammps" / "trajectory.lammpstrj").read_text())
    scene = tmp_path / "scene.toml"
    scene.write_text(small_scene().with_overrides({"lammps.stiffness": 4e5}).to_toml())
    refused(capsys, "its steps fit neither engine's time step for this scene", dump, "--scene", scene,
            "--out", tmp_path / "o")


def test_out_inside_a_run_or_holding_another_run_refused(runs, tmp_path, capsys):
    """--out inside a run directory, the source run itself, or a directory of another run: refused (exit 3)."""
    for out, words in ((runs / "reference" / "analysed", "inside the run directory"),
                       (runs / "lammps", "holds files of another run"),
                       (tmp_path / "taken", "holds files of another run")):
        if out.name == "taken":
            out.mkdir()
            (out / "notes.txt").write_text("mine")
        code, err = analyse(capsys, runs / "reference", "--out", out)
        assert code == 3 and words in err and len(err.strip().splitlines()) == 1, err
    assert not (runs / "reference" / "analysed").exists()
    assert (tmp_path / "taken" / "notes.txt").read_text() == "mine"
    # an earlier analysis is replaced
    assert analyse(capsys, runs / "reference", "--out", tmp_path / "again")[0] == 0
    assert analyse(capsys, runs / "lammps", "--out", tmp_path / "again")[0] == 0
    assert json.loads((tmp_path / "again" / "summary.json").read_text())["engine"] == "lammps-analysed"
