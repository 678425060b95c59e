"""The Python API: granlmp.load_scene, run, open_run, validate, on tiny scenes.

What is checked: the Run object reads back exactly the files the run wrote (profiles.csv
as a DataFrame with its error columns, summary.json, manifest.json), a second call reuses
a complete directory, bad input raises the package's exception with the same one line as
the command line and leaves no directory behind, validate's verdict table and exit status
are the ones it wrote to validate.json, and the README's Python example runs as written.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import granlmp
from granlmp.errors import GranlmpError, InputError
from granlmp.rundir import RunDir, read_csv_columns

REPO = Path(__file__).resolve().parents[1]
#: A short demo: 110 disks, 20 time units of equilibration and 60 of sampling (well under a second).
SHORT = {"run.equilibration_time": 20.0, "run.sampling_time": 60.0}


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("api") / "ref"
    return granlmp.run(granlmp.load_scene("demo", SHORT), out=out)


def test_run_returns_the_run_directory_as_an_object(reference_run):
    assert reference_run.outcome == "complete" and reference_run.status == "complete"
    assert reference_run.manifest["engine"] == "reference" == reference_run.engine
    assert reference_run.summary["n_particles"] == 110
    frame = reference_run.profiles
    written = read_csv_columns(RunDir(reference_run.path).profiles_file)
    assert list(frame.columns) == list(written)
    assert {"density_ratio", "density_ratio_err", "temperature", "temperature_err"} <= set(frame.columns)
    np.testing.assert_array_equal(frame["density_ratio"].to_numpy(), written["density_ratio"])
    # the paper's normalisation (eq. bcnorm): rho summed over bins times bin width times W is N
    s = reference_run.scene.system
    width = s.length / len(frame)
    assert frame["density_ratio"].sum() * width * s.width * 2 / np.sqrt(3) == pytest.approx(110, rel=1e-9)
    assert len(reference_run.timeseries) > 0


def test_open_run_and_a_second_call_reuse_the_directory(reference_run):
    opened = granlmp.open_run(reference_run.path)
    assert opened.summary == reference_run.summary and opened.outcome == "opened"
    again = granlmp.run(granlmp.load_scene("demo", SHORT), out=reference_run.path)
    assert again.outcome == "reused"


def test_load_scene_takes_a_bundled_name_and_keyword_overrides():
    scene = granlmp.load_scene("demo", run__sampling_time=60.0, system__restitution=0.95)
    assert scene.run.sampling_time == 60.0 and scene.system.restitution == 0.95
    assert scene == granlmp.load_scene(REPO / "inputs" / "scenes" / "demo.toml",
                                       {"run.sampling_time": 60.0, "system.restitution": 0.95})


@pytest.mark.parametrize("call, cli", [
    (dict(overrides={"system.restitution": 1.5}), ["--set", "system.restitution=1.5"]),
    (dict(engine="gromacs"), ["--engine", "gromacs"]),
    (dict(ranks=2), ["--np", "2"]),
])
def test_bad_input_through_the_api_is_the_cli_s_one_line_and_leaves_nothing(tmp_path, call, cli):
    out = tmp_path / "never"
    with pytest.raises(InputError) as err:
        granlmp.run("demo", out=out, **call)
    assert isinstance(err.value, GranlmpError) and err.value.exit_status == 2
    assert "\n" not in str(err.value) and not out.exists()
    proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "run", "demo", "--out", str(out), *cli],
                          capture_output=True, text=True)
    if cli[0] == "--engine":  # argparse refuses it before granlmp sees it
        assert proc.returncode == 2 and "gromacs" in proc.stderr
    else:
        assert proc.returncode == 2 and proc.stderr.strip() == f"granlmp: error: {err.value}"
    assert not out.exists()


def test_a_refused_directory_raises_a_run_failure_and_keeps_the_other_files(tmp_path):
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(granlmp.RunFailure) as err:
        granlmp.run("demo", out=out, overrides=SHORT)
    assert err.value.exit_status == 3 and "did not write" in str(err.value)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def _readme_python_example() -> str:
    readme = (REPO / "README.md").read_text()
    block = readme[readme.index("From Python"):]
    return re.search(r"```python\n(.*?)```", block, re.S).group(1)


@pytest.fixture(scope="module")
def readme_example(tmp_path_factory):
    """The README's Python example, run as written in a fresh directory (one process)."""
    cwd = tmp_path_factory.mktemp("readme")
    proc = subprocess.run([sys.executable, "-c", _readme_python_example()], cwd=cwd, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ, PYTHONPATH=""))
    return cwd, proc


def test_the_readme_python_example_runs_as_written(readme_example):
    cwd, proc = readme_example
    assert proc.returncode == 0, proc.stderr
    assert granlmp.open_run(cwd / "runs" / "demo-ref").status == "complete"
    assert (cwd / "runs" / "validate-api" / "report.md").is_file()


def test_validate_returns_verdicts_and_the_exit_status_it_wrote(readme_example):
    """Two seeds of each engine on a short demo (the README example's runs, reused): the verdict
    table as a DataFrame equals validate.json's, the status follows the verdicts, report() writes
    the markdown."""
    out = readme_example[0] / "runs" / "validate-api"
    found = granlmp.validate(granlmp.load_scene("demo", SHORT), seeds=2, out=out, jobs=2)
    table = found.verdicts
    assert list(table.columns) == ["quantity", "difference", "low", "high", "tolerance", "verdict"]
    written = json.loads((out / "validate.json").read_text())
    assert found.exit_status == written["status"]
    by_quantity = {q["quantity"]: q for q in written["agreements"]}
    assert set(table["quantity"]) == set(by_quantity)
    for row in table.itertuples():
        assert row.difference == pytest.approx(by_quantity[row.quantity]["relative_difference"], rel=1e-12)
        assert row.low <= row.difference <= row.high
    expected = 1 if (table["verdict"] == "outside").any() else 4 if (table["verdict"] == "unresolved").any() else 0
    assert found.exit_status == expected  # (no one-state test below 4 seeds: 2 seeds cannot give 5)
    report = found.report(out.parent / "copy.md")
    assert report.read_text() == (out / "report.md").read_text()


def test_the_manifest_records_how_the_run_was_made(reference_run):
    """Provenance a referee can follow: the checkout's commit, the versions, the call, the host, the times."""
    manifest = reference_run.manifest
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    assert manifest["git_commit"] == head and isinstance(manifest["git_dirty"], bool)
    assert manifest["python"].count(".") == 2 and manifest["status"] == "complete"
    assert {"numpy", "scipy", "numba", "lammps", "mpich"} <= {k for k, v in manifest["versions"].items() if v}
    assert manifest["command"].startswith("granlmp.run(scene 'demo', engine 'reference'")
    assert manifest["host"] and manifest["started"] <= manifest["ended"]


def test_overwrite_of_a_killed_run_removes_its_files_and_keeps_the_user_s(tmp_path):
    """A run killed before its end (SIGKILL: no file list in its manifest) is started again with
    overwrite: its own files (granlmp's names, written since it started) go; a file of the user's
    from before the run, even with a granlmp-like name, is kept and the overwrite refused."""
    import time

    from granlmp.runs import write_manifest

    scene = granlmp.load_scene("demo", SHORT)
    for user_file in (None, "lammps.in"):
        out = tmp_path / f"killed-{user_file}"
        out.mkdir()
        if user_file:
            (out / user_file).write_text("the user's")
            time.sleep(0.01)
        write_manifest(RunDir(out), scene, "reference")
        (out / "scene.toml").write_text(scene.to_toml())
        (out / "timeseries.csv").write_text("time,temperature\n0,1\n")
        if user_file:
            with pytest.raises(granlmp.RunFailure, match="lammps.in"):
                granlmp.run(scene, out=out, overwrite=True)
            assert sorted(p.name for p in out.iterdir()) == ["lammps.in", "manifest.json", "scene.toml",
                                                             "timeseries.csv"]
        else:
            assert granlmp.run(scene, out=out, overwrite=True).outcome == "complete"
