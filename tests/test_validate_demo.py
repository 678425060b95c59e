"""``granlmp validate`` through the command line on its defaults: the demo is within every
default tolerance, the bundled soft example is outside in the pressure, with the minus sign
of a soft contact's short effective diameter.

Slow (the demo is `make demo`: 16 + 4 runs, about 3 minutes on 2 free cores; the soft
example another 16 + 4 short ones): ``pytest --runslow``.  The default test run covers the
same code path on shorter runs (tests/test_crosscheck.py).
"""

import json
import subprocess
import sys

import pytest

from granlmp.paths import DEFAULT_SCENE, SCENES_DIR
from granlmp.scene import VALIDATE_TOLERANCES, load_scene

pytestmark = pytest.mark.slow


def validate(*args):
    return subprocess.run([sys.executable, "-m", "granlmp.cli", "validate", *args, "--quiet"],
                          capture_output=True, text=True, timeout=7200)


def test_the_demo_is_within_every_default_tolerance(tmp_path):
    res = validate("--out", str(tmp_path))
    assert res.returncode == 0, res.stderr[-2000:]
    results = json.loads((tmp_path / "validate.json").read_text())
    assert results["status"] == 0
    # one state: the median/MAD rule flags none of the 16 + 4 seeds (docs/validation.md, "One state")
    assert results["outliers"] == [] and all(st["tested"] and not st["outliers"] for st in results["one_state"].values())
    agreements = {a["quantity"]: a for a in results["agreements"]}
    assert set(agreements) == set(VALIDATE_TOLERANCES)
    for q, a in agreements.items():
        assert a["verdict"] == "within" and a["tolerance"] == VALIDATE_TOLERANCES[q], a["sentence"]
        assert a["half_width"] < a["tolerance"] and a["runs_a"] == 16 and a["runs_b"] == 4
    # the soft contact shows, within its tolerance: collisions fewer, flights longer (its low Z
    # is below what 4 LAMMPS seeds resolve: docs/validation.md, "Bulk Z")
    assert agreements["collision_rate"]["interval"][1] < 0 and agreements["mean_free_path"]["interval"][0] > 0
    text = (tmp_path / "report.md").read_text()
    assert text.index("| quantity | exact engine | LAMMPS |") < text.index("## Tolerances")
    assert "every quantity is within its tolerance" in text


def test_the_soft_example_is_outside_in_the_pressure_and_low(tmp_path):
    scene = SCENES_DIR / "demo_soft.toml"
    assert load_scene(scene).lammps.stiffness < load_scene(DEFAULT_SCENE).lammps.stiffness / 10
    res = validate(str(scene), "--out", str(tmp_path))
    assert res.returncode == 1, res.stderr[-2000:]
    agreements = {a["quantity"]: a for a in json.loads((tmp_path / "validate.json").read_text())["agreements"]}
    for q in ("pressure_far_wall", "pressure_side_walls", "mean_pressure_xx", "pressure_xx",
              "compressibility_far_wall_mid"):
        a = agreements[q]
        assert a["verdict"] == "outside" and a["relative_difference"] < 0 and a["interval"][1] < -a["tolerance"], a
    assert agreements["pressure_far_wall"]["tolerance"] == 0.02  # from the scene's [validate] table
    row = next(line for line in (tmp_path / "report.md").read_text().splitlines() if "(`pressure_far_wall`) |" in line)
    assert "**outside**" in row and "| ±2% |" in row
