"""The extremes matrix: every engine at the edges of its range, and the hydrodynamic solver.

Rows: restitution r = 1, 0.999, 0.9, 0.5, 0; area fraction 0.001 ... 0.85 (and the
refusals above what the lattice start reaches, and of a random start above 0.45);
N = 1, 2, 10^4; boxes 5 x 5, 1330 x 88, 20 x 2000.  Each cell is run for each engine that
can take it (reference: event-driven, LAMMPS: soft spheres) and for ``granlmp.analysis.theory.hydro.solve``
at the matching N, W, L, r.  A cell either completes with its invariants checked or fails
with a specific one-line message and exit status (2 bad input, 3 a stopped or refused run),
never a hang (every run is a subprocess with a timeout), a NaN in an output file or a
traceback.

Invariants of a completed run (:func:`check_run_dir`):

- ``summary.json`` parses without NaN/Infinity, status complete, ``n_particles`` = N;
- no NaN or inf in any CSV cell (empty cells are how undefined values are written) or npz;
- particle count: sum over bins of rho * bin width * W = N (eq. bcnorm normalisation; every
  sample counts every disk, so this holds to rounding), LAMMPS ``atoms_lost`` = 0;
- reference: no overlap at any event (``debug_overlaps=True``: max overlap <= 1e-8 d,
  round-off only), energy bookkeeping injected - dissipated - Delta KE = 0 to 1e-9 of the
  injected energy, nothing dissipated at r = 1; LAMMPS: max overlap below 0.1 d;
- energy balance where a steady state exists (the restitution row, 40 time units after 40
  of equilibration): the mean injected minus dissipated power, in units of its block
  standard error, below Student's t quantile at two-sided 1e-3 with blocks - 1 degrees of
  freedom (5.41 for 8 blocks): a false alarm once in a thousand cells.

Outcomes go to the JSON file named by ``GRANLMP_EXTREMES_REPORT`` (if set), from which
``python -m granlmp.workflows.extremes_doc FILE > docs/extremes.md`` writes the documented table.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from granlmp.scene import RHO_CLOSE, scene_from_dict

TIMEOUT_S = 300  # a hang is a failure; the largest cell takes ~20 s on a loaded machine
REFERENCE_DRIVER = """
import sys
import granlmp.reference
from granlmp.scene import load_scene
try:
    granlmp.reference.run_scene(load_scene(sys.argv[1]), sys.argv[2], quiet=True, debug_overlaps=True)
except granlmp.reference.RunError as err:
    print(f"granlmp run: stopped: {err}", file=sys.stderr)
    sys.exit(3)
"""

# ----------------------------------------------------------------------------- the matrix
# id: (row, value, scene, expectations); expectations per engine: None = completes,
# (exit status, regex) = refused with that status and a message matching regex.
FAST_RUN = {"equilibration_time": 2.0, "sampling_time": 4.0, "sample_interval": 0.5, "blocks": 4}
STEADY_RUN = {"equilibration_time": 40.0, "sampling_time": 40.0, "sample_interval": 0.5, "blocks": 8}


def _cell(row, value, n, length, width, r, run=FAST_RUN, bins=5, placement=None, expect=None,
          slow=(), steady=False):
    system = {"n_particles": n, "length": float(length), "width": float(width), "restitution": float(r)}
    if placement:
        system["placement"] = placement
    return {"row": row, "value": value, "scene": {"system": system, "run": dict(run, seed=7),
                                                  "measure": {"bins": bins, "velocity_histograms": False}},
            "expect": expect or {}, "slow": tuple(slow), "steady": steady}


LAMMPS_R0 = (3, r"system\.restitution = 0 .*coeff_restitution.*reference engine")
LATTICE_FULL = (2, r"system\.n_particles: 997 disks \(area fraction 0\.870\) do not fit the lattice start.*"
                   r"allowed \[1, 986\]")
LATTICE_ABOVE_CLOSE = (2, r"system\.n_particles: 1100 disks \(area fraction 0\.960\) do not fit the lattice start")
RANDOM_FULL = (2, r"system\.n_particles: area fraction 0\.700 is above what a random start reaches")

CELLS = {
    # restitution: 60 disks in 20 x 10 (area fraction 0.24), thermal wall, steady window
    "r=1": _cell("restitution", "1 (exactly)", 60, 20, 10, 1.0, STEADY_RUN, steady=True),
    "r=0.999": _cell("restitution", "0.999", 60, 20, 10, 0.999, STEADY_RUN, steady=True, slow=("lammps",)),
    "r=0.9": _cell("restitution", "0.9", 60, 20, 10, 0.9, STEADY_RUN, steady=True),
    "r=0.5": _cell("restitution", "0.5", 60, 20, 10, 0.5, STEADY_RUN, steady=True, slow=("lammps",)),
    "r=0": _cell("restitution", "0", 60, 20, 10, 0.0, STEADY_RUN, steady=True, expect={"lammps": LAMMPS_R0}),
    # area fraction, r = 0.9
    "phi=0.001": _cell("area fraction", "0.001", 13, 100, 100, 0.9),
    "phi=0.01": _cell("area fraction", "0.01", 127, 100, 100, 0.9, slow=("lammps",)),
    "phi=0.3": _cell("area fraction", "0.3", 344, 30, 30, 0.9),
    "phi=0.7": _cell("area fraction", "0.7 (lattice)", 802, 30, 30, 0.9, slow=("lammps",)),
    "phi=0.85": _cell("area fraction", "0.85 (lattice)", 974, 30, 30, 0.9),
    "phi=0.87": _cell("area fraction", "0.87 (above the lattice start)", 997, 30, 30, 0.9,
                      expect={"reference": LATTICE_FULL, "lammps": LATTICE_FULL}),
    "phi=0.96": _cell("area fraction", "0.96 (above close packing, 0.907)", 1100, 30, 30, 0.9,
                      expect={"reference": LATTICE_ABOVE_CLOSE, "lammps": LATTICE_ABOVE_CLOSE}),
    "phi=0.7-random": _cell("area fraction", "0.7 with placement = random", 802, 30, 30, 0.9, placement="random",
                            expect={"reference": RANDOM_FULL, "lammps": RANDOM_FULL}),
    # number of disks, r = 0.9
    "N=1": _cell("N", "1", 1, 10, 10, 0.9),
    "N=2": _cell("N", "2", 2, 10, 10, 0.9),
    "N=10^4": _cell("N", "10^4", 10_000, 170, 170, 0.9,
                    {"equilibration_time": 0.0, "sampling_time": 1.0, "sample_interval": 0.5, "blocks": 2},
                    bins=10, slow=("lammps",)),
    # boxes, r = 0.95
    "box=5x5": _cell("box", "5 x 5", 5, 5, 5, 0.95),
    "box=1330x88": _cell("box", "1330 x 88 (area fraction 0.01)", 1490, 1330, 88, 0.95,
                         {"equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 0.5, "blocks": 2},
                         bins=20),
    "box=20x2000": _cell("box", "20 x 2000 (area fraction 0.05)", 2546, 20, 2000, 0.95,
                         {"equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 0.5, "blocks": 2},
                         bins=10, slow=("lammps",)),
}
ENGINES = ("reference", "lammps", "hydro")

_OUTCOMES: list[dict] = []


@pytest.fixture(scope="module", autouse=True)
def extremes_report():
    """Write every cell's outcome to $GRANLMP_EXTREMES_REPORT at the end of the module."""
    yield
    path = os.environ.get("GRANLMP_EXTREMES_REPORT")
    if path:
        matrix = [{"id": cid, "row": c["row"], "value": c["value"], "scene": c["scene"], "slow": list(c["slow"]),
                   "steady": c["steady"]} for cid, c in CELLS.items()]
        Path(path).write_text(json.dumps({"matrix": matrix, "outcomes": _OUTCOMES}, indent=1) + "\n")


def _params():
    out = []
    for cid, c in CELLS.items():
        for engine in ENGINES:
            marks = [pytest.mark.slow] if engine in c["slow"] else []
            out.append(pytest.param(cid, engine, marks=marks, id=f"{cid}-{engine}"))
    return out


# ----------------------------------------------------------------------------- invariants
def _no_nan_json(text: str):
    def bad(token):
        raise AssertionError(f"summary.json holds {token}")
    return json.loads(text, parse_constant=bad)


def check_no_nan_files(out: Path) -> None:
    """Every CSV cell empty or a finite number; every npz array of the results finite (the
    checkpoint is the engine's state, whose event times are inf where no event is due)."""
    for path in out.glob("*.csv"):
        lines = path.read_text().splitlines()
        for line in lines[1:]:
            for cell in line.split(","):
                if cell == "":
                    continue
                value = float(cell)
                assert math.isfinite(value), f"{path.name}: {cell!r}"
    for path in out.glob("*.npz"):
        if path.name == "checkpoint.npz":
            continue
        with np.load(path) as data:
            for name in data.files:
                assert np.all(np.isfinite(data[name])), f"{path.name}:{name} not finite"


def check_run_dir(out: Path, scene, engine: str, steady: bool) -> dict:
    """The invariants of the module docstring; returns the measured numbers for the report."""
    from granlmp.analysis.stats.balance import energy_balance
    from granlmp.rundir import RunDir
    summary = _no_nan_json((out / "summary.json").read_text())
    assert summary["status"] == "complete", summary.get("stop_reason")
    n = scene.system.n_particles
    assert summary["n_particles"] == n
    check_no_nan_files(out)
    rd = RunDir(out)
    prof = rd.read_profiles()
    width = scene.system.length / scene.measure.bins
    counted = float(np.nansum(prof["density_ratio"]) * RHO_CLOSE * width * scene.system.width)
    assert counted == pytest.approx(n, rel=1e-9), "particle count (eq. bcnorm) not conserved"
    info = {"wall_time_s": summary["wall_time_s"], "collisions_sampled": summary["collisions_sampled"]}
    ts = rd.read_timeseries()
    injected = summary["energy_injected"]
    if engine == "reference":
        assert summary["max_overlap"] <= 1e-8, summary["max_overlap"]
        info["max_overlap"] = summary["max_overlap"]
        info["tc_collisions"] = summary.get("tc_collisions")
        ke = np.asarray(ts["kinetic_energy"])
        t = np.asarray(ts["time"])
        t0 = scene.run.equilibration_time
        i0 = int(np.argmin(np.abs(t - t0)))
        dke = float(ke[-1] - ke[i0])
        if injected > 0:
            book = (injected - summary["energy_dissipated"] - dke) / injected
            assert abs(book) < 1e-9, f"energy bookkeeping {book:.3g}"
            info["bookkeeping_error"] = book
        if scene.system.restitution == 1.0:
            assert abs(summary["energy_dissipated"]) <= 1e-12 * max(abs(injected), 1.0)
    else:
        assert summary["atoms_lost"] == 0
        assert summary["max_overlap"] < 0.1
        info["max_overlap"] = summary["max_overlap"]
    if steady and scene.system.n_particles > 1:
        eb = energy_balance(ts, scene.run.equilibration_time, scene.run.blocks)
        bound = float(stats.t.isf(0.5e-3, scene.run.blocks - 1))
        info["balance_deviation"] = eb.deviation
        info["balance_bound"] = bound
        info["injected_rate"] = eb.injected_rate
        assert abs(eb.deviation) < bound, f"energy imbalance {eb.imbalance:.3g} = {eb.deviation:.2f} sigma"
    return info


# ----------------------------------------------------------------------------- runners
def _run_engine(scene_path: Path, out: Path, engine: str):
    if engine == "reference":
        cmd = [sys.executable, "-c", REFERENCE_DRIVER, str(scene_path), str(out)]
    else:
        cmd = [sys.executable, "-m", "granlmp.cli", "run", str(scene_path), "--engine", engine,
               "--out", str(out), "--quiet"]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{engine} hung: no exit within {TIMEOUT_S} s")
    return proc, time.monotonic() - t0


def _cli_refusal(scene_path: Path, out: Path, engine: str):
    """The refusal through the real command line (exit status and one line, no traceback)."""
    proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "run", str(scene_path), "--engine", engine,
                           "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=TIMEOUT_S)
    return proc


class _Alarm(Exception):
    pass


def _solve_with_timeout(seconds, *args):
    from granlmp.analysis.theory.hydro import solve

    def handler(signum, frame):
        raise _Alarm()
    old = signal.signal(signal.SIGALRM, handler)
    signal.alarm(seconds)
    try:
        return solve(*args)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _record(cid, engine, **fields):
    _OUTCOMES.append({"id": cid, "engine": engine} | fields)


@pytest.mark.parametrize("cid, engine", _params())
def test_extreme_cell(cid, engine, tmp_path):
    cell = CELLS[cid]
    expect = cell["expect"].get(engine)
    data = {"name": f"extreme_{re.sub('[^a-z0-9]+', '_', cid.lower())}"} | cell["scene"]
    scene_path = tmp_path / "scene.toml"
    from granlmp.scene import SceneError, dict_to_toml
    scene_path.write_text(dict_to_toml(data))
    out = tmp_path / "run"

    if engine == "hydro":
        s = data["system"]
        from granlmp.analysis.theory.closures import HydroError
        try:
            t0 = time.monotonic()
            sol = _solve_with_timeout(60, s["n_particles"], s["width"], s["length"], s["restitution"])
        except _Alarm:
            pytest.fail("granlmp.analysis.theory.hydro.solve hung (> 60 s)")
        except HydroError as err:
            msg = str(err)
            assert msg and "\n" not in msg and "nan" not in msg.lower()
            _record(cid, engine, outcome="refused", message=msg, exit_code=None)
            return
        wall = time.monotonic() - t0
        assert isinstance(sol.message, str) and sol.message
        if sol.success:
            assert np.all(np.isfinite(sol.density_ratio)) and np.all(sol.density_ratio > 0)
            assert np.isfinite(sol.z_heated_wall) and np.isfinite(sol.z_far_wall)
            _record(cid, engine, outcome="pass", wall_time_s=wall,
                    details={"density_ratio_heated_wall": float(sol.density_ratio[0]),
                             "density_ratio_far_wall": float(sol.density_ratio[-1]),
                             "normalisation_error": float(sol.normalisation_error)})
        else:
            assert not np.any(np.isnan(sol.density_ratio)), "failed solution carries NaN"
            _record(cid, engine, outcome="no solution", message=sol.message, wall_time_s=wall)
        return

    try:
        scene = scene_from_dict(data)
    except SceneError:
        scene = None
    if expect is not None:
        status, pattern = expect
        proc = _cli_refusal(scene_path, out, engine)
        err = proc.stderr.strip()
        assert proc.returncode == status, (proc.returncode, err)
        assert "Traceback" not in proc.stderr, err
        assert len(err.splitlines()) == 1, err
        assert re.search(pattern, err), err
        if out.exists():  # whatever a refused run left must not hold NaN either
            check_no_nan_files(out)
        _record(cid, engine, outcome="refused", exit_code=proc.returncode,
                message=err.replace(str(scene_path), "SCENE.toml"))
        return
    assert scene is not None, "a cell expected to run has an invalid scene"
    proc, wall = _run_engine(scene_path, out, engine)
    assert proc.returncode == 0, f"exit {proc.returncode}: {proc.stderr.strip()[-2000:]}"
    assert "Traceback" not in proc.stderr
    info = check_run_dir(out, scene, engine, cell["steady"])
    _record(cid, engine, outcome="pass", exit_code=0, wall_time_s=wall, details=info)
