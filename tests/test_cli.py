"""The command line: help, one-line errors with exit status 2, no traceback."""

import json
import subprocess
import sys

import pytest

from granlmp.cli import build_parser, main
from granlmp.paths import DEFAULT_SCENE


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "granlmp.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_help_lists_every_subcommand():
    out = run_cli("--help")
    assert out.returncode == 0
    for command in ("run", "check", "solve", "fit", "analyse", "validate", "report",
                    "reproduce", "tradeoff"):
        assert command in out.stdout


@pytest.mark.parametrize("command", ["run", "check", "validate", "reproduce", "analyse"])
def test_help_of_each_subcommand(command):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args([command, "--help"])
    assert info.value.code == 0


BAD_SCENES = {
    "typo": ("[system]\nn_particles = 10\nlength = 10.0\nwidth = 10.0\nrestitusion = 0.9\n",
             "system.restitusion: unknown key (did you mean 'restitution'?)"),
    "range": ("[system]\nn_particles = 10\nlength = 10.0\nwidth = 10.0\nrestitution = 1.5\n",
              "system.restitution: 1.5 is out of range; allowed [0.0, 1.0]"),
    "type": ("[system]\nn_particles = \"ten\"\nlength = 10.0\nwidth = 10.0\nrestitution = 0.5\n",
             "system.n_particles: expected an integer"),
    "crowded": ("[system]\nn_particles = 500\nlength = 10.0\nwidth = 10.0\nrestitution = 0.5\n",
                "system.n_particles: 500 disks"),
    "interval": ("[system]\nn_particles = 10\nlength = 10.0\nwidth = 10.0\nrestitution = 0.5\n"
                 "[run]\nsampling_time = 1.0\nsample_interval = 2.0\n",
                 "run.sample_interval: 2.0 is longer than run.sampling_time"),
}


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
@pytest.mark.parametrize("command", ["check", "run"])
def test_bad_scene_one_line_exit_2(tmp_path, case, command):
    text, expected = BAD_SCENES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text('name = "bad"\n' + text)
    out_dir = tmp_path / "out"
    args = [command, str(path)] + (["--out", str(out_dir)] if command == "run" else [])
    res = run_cli(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert str(path) in lines[0] and expected in lines[0]
    assert not out_dir.exists()  # nothing half-written


def test_bad_override_exit_2(capsys):
    assert main(["check", str(DEFAULT_SCENE), "--set", "run.sed=3"]) == 2
    assert "run.sed: unknown key (did you mean 'seed'?)" in capsys.readouterr().err


def test_check_prints_resolved_scene(capsys):
    assert main(["check", str(DEFAULT_SCENE)]) == 0
    out = capsys.readouterr().out
    assert 'name = "demo"' in out and "[lammps]" in out


def test_import_granlmp_does_not_import_lammps():
    code = "import sys, granlmp, granlmp.cli, granlmp.scene, granlmp.analysis.measure.observables; " \
           "print('lammps' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "False"


@pytest.mark.parametrize("args, message", [
    (("run", str(DEFAULT_SCENE), "--engine", "lammps", "--np", "0"), "argument --np: 0 is out of range; allowed >= 1"),
    (("run", str(DEFAULT_SCENE), "--np", "two"), "argument --np: 'two' is not an integer; allowed >= 1"),
    (("reproduce", "--out", "never", "--jobs", "-1"), "argument --jobs: -1 is out of range; allowed >= 1"),
    (("run", str(DEFAULT_SCENE), "--np", "2"), "--np: 2 ranks: --np applies to --engine lammps only"),
])
def test_bad_counts_exit_2(tmp_path, args, message):
    """Rank and job counts are checked before anything runs: one line, exit 2, nothing written."""
    out = subprocess.run([sys.executable, "-m", "granlmp.cli", *args], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("extra, option", [([str(DEFAULT_SCENE)], "SCENE"), (["--set", "run.seed=2"], "--set"),
                                           (["--overwrite"], "--overwrite")])
def test_resume_takes_the_run_directory_alone(tmp_path, capsys, extra, option):
    """--resume reads scene and engine from DIR: a scene, an override or --overwrite beside it is bad input."""
    assert main(["run", "--resume", "--out", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"granlmp: error: {option}: not with --resume: the run directory holds the scene and the engine"
    assert not any(tmp_path.iterdir())


def test_resume_needs_out(capsys):
    assert main(["run", "--resume"]) == 2
    assert "--out: --resume takes the run directory alone: granlmp run --resume --out DIR" in capsys.readouterr().err


def test_run_engine_defaults_to_reference(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('name = "s"\n[system]\nn_particles = 10\nlength = 10.0\nwidth = 10.0\nrestitution = 0.9\n'
                     '[run]\nequilibration_time = 0.0\nsampling_time = 4.0\nsample_interval = 0.5\nblocks = 2\n'
                     '[measure]\nbins = 4\nvelocity_histograms = false\n')
    res = run_cli("run", str(scene), "--out", str(tmp_path / "run"), "--quiet")
    assert res.returncode == 0, res.stderr
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["engine"] == "reference"
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["engine"] == "reference"


def test_run_draws_its_profiles_figure_unless_asked_not_to(tmp_path):
    """granlmp run writes profiles.png beside profiles.csv (a PNG of the run's profiles and time
    series); --no-figure writes none; the figure is granlmp's file (a second run reuses the directory)."""
    import matplotlib.image

    for extra, drawn in (((), True), (("--no-figure",), False)):
        out = tmp_path / f"run{len(extra)}"
        proc = run_cli("run", "demo", "--set", "run.sampling_time=20", "--set", "run.equilibration_time=10",
                       "--out", str(out), "--quiet", *extra)
        assert proc.returncode == 0, proc.stderr
        assert (out / "profiles.png").is_file() == drawn
        if drawn:
            image = matplotlib.image.imread(out / "profiles.png")
            assert image.shape[0] > 300 and (image[..., :3] < 0.9).mean() > 0.03
    again = run_cli("run", "demo", "--set", "run.sampling_time=20", "--set", "run.equilibration_time=10",
                    "--out", str(tmp_path / "run0"), "--quiet")
    assert again.returncode == 0 and "already complete" in again.stdout, again.stderr
