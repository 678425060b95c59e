"""``granlmp tradeoff``: LAMMPS speed against accuracy, measured against the exact engine.

One scene, run on the reference (event-driven, exact) engine and on a grid of LAMMPS
settings (normal model, stiffness, steps per contact), every run with the same
statistical effort: the same scene, equilibration, sampling time, sample interval and
blocks.  For each LAMMPS run: wall time, atom-steps per second, the effective restitution
(head-on collisions at that setting, averaged over the contact phase,
:func:`granlmp.lammps.effective_restitution`), the largest overlap, and the error
of the density, temperature and mean-free-path profiles against the reference run.

Errors, and how noise is separated from them
--------------------------------------------
The reference engine is cheap, so the reference profile is the mean of K reference runs
that differ only in the seed (:class:`Ensemble`); the standard deviation sigma_i over them
is the noise of one run at this effort, bin by bin.  Block errors are not used for the
comparison: in a dense, cold gas the blocks can be shorter than the correlation time, and
the check of the block errors against the seed scatter is reported instead.  For
quantity q and bin i, a LAMMPS run a_i against the reference mean b_i:

- ``max_abs_z``: max_i |z_i|, z_i = (a_i - b_i) / sqrt(sigma_i^2 + sigma_i^2 / K) (Welch t
  with K - 1 degrees of freedom mapped to a normal deviate,
  :func:`analysis.compare.compare_quantity`); ``z_bound`` is Bonferroni's bound at
  family-wise level 1e-3, valid whatever the correlation between bins.
- ``chi2_dof``: sum z_i^2 / bins (about 1 when the engines agree and bins are independent).
- ``rel``: mean_i |a_i - b_i| / |b_i|, the plain relative error.  It contains the noise of
  the run, so the same statistic of one reference seed against the mean of the others
  (``noise floor``) is reported beside it: a LAMMPS run cannot look better than that floor.
- ``sys``: the noise-corrected systematic relative error,
  sqrt(max(0, mean_i [(a_i - b_i)^2 - s_a^2 - s_b^2] / b_i^2)): the rms relative
  difference with the expected noise variance subtracted.  Zero means "not resolved from
  noise"; values much below the noise floor are not resolved either.

The settings table ("for an error below 1% / 3% / 10%") picks, per quantity, the cheapest
completed setting (by wall time) whose ``sys`` is below the threshold, and says where the
threshold is below the noise floor (there the answer is limited by the statistics).

Also measured: the reference engine's TC time against its effect on the profiles (runs at
other ``reference.tc``, compared with the default one and with the seed floor); compiled
against interpreted speed (a short run in a subprocess with ``NUMBA_DISABLE_JIT=1``); and
the wall time each engine needs for a 1% density profile, from the measured error bars,
which scale as 1/sqrt(sampling time).

Outputs in ``--out``: ``tradeoff.csv`` (one row per run), ``tradeoff.png`` (error against
wall time, Pareto front marked), ``tradeoff.md`` (tables), ``tradeoff.json`` (the numbers of
the tables).  Runs go to ``--runs`` (default OUT/runs); complete runs are reused.

``python -m granlmp.workflows.tradeoff readme DIR ...`` writes the summary README of several outputs.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.compare import compare_quantity
from granlmp.workflows.report import fmt_cell
from granlmp.rundir import RunDir, write_json
from granlmp.workflows.runner import RunTask, run_state, run_tasks
from granlmp.scene import Scene, SceneError, load_scene

#: profiles compared; pressure_xx is P_xx(x), kinetic plus collisional (analysis.stress), which
#: momentum balance makes the far-wall pressure at every x: where soft contacts shorten the
#: effective diameter it shows first
QUANTITIES = ("density_ratio", "temperature", "mean_free_path", "pressure_xx")
#: quantities that are one number across the bins (P_xx is the far-wall pressure at every x):
#: a single run's offset is not averaged down over the bins, so only means of several LAMMPS
#: seeds resolve their errors (measured: in the dense scene the single runs of every setting,
#: which all start from the same state, read 4-12% low; the 8-seed means of the default do not)
ONE_NUMBER = ("pressure_xx",)
NAMES = {"density_ratio": "density", "temperature": "temperature", "mean_free_path": "mean free path",
         "pressure_xx": "pressure P_xx"}
THRESHOLDS = (0.01, 0.03, 0.10)
TARGET_DENSITY_ERROR = 0.01

#: The full grid: (normal model, stiffness, steps per contact).  Not the full product
#: (4 x 5 x 2 = 40 runs): each axis is covered through the default (hooke, 1e5, 15) —
#: stiffness 1e3 ... 1e6 at 15 steps, steps 5 ... 50 at 1e5, for both models — plus the
#: cheapest corner (hooke 1e4, 5 steps).  Soft settings the engine refuses (predicted
#: overlap above 0.1 d) are rows with the engine's message.
GRID_FULL = (
    ("hooke", 1e3, 15), ("hooke", 1e4, 15), ("hooke", 1e5, 15), ("hooke", 1e6, 15),
    ("hooke", 1e5, 5), ("hooke", 1e5, 10), ("hooke", 1e5, 30), ("hooke", 1e5, 50),
    ("hooke", 1e4, 5),
    ("hertz", 1e4, 15), ("hertz", 1e5, 15), ("hertz", 1e6, 15),
    ("hertz", 1e5, 5), ("hertz", 1e5, 50),
)
#: --quick: two runnable settings and one refusal (the machinery, not the answer).
GRID_QUICK = (("hooke", 1e5, 15), ("hertz", 1e5, 5), ("hooke", 1e3, 15))
TC_FULL = (0.0, 1e-8, 1e-5, 1e-4)
TC_QUICK = (1e-4,)
#: extra reference seeds: the noise floor and the check of the block errors
SEEDS_FULL = 7
SEEDS_QUICK = 2
#: the compiled-against-interpreted runs: samples, and events aimed at (at most this time)
SPEED_RUN_SAMPLES = 40
#: LAMMPS seeds beyond the first (``--lammps-seeds``) are scene seed + this + j, apart from
#: the reference seeds
LAMMPS_SEED_OFFSET = 1000
SPEED_RUN_EVENTS = 200_000
SPEED_RUN_MAX_TIME = 20_000.0


@dataclass(frozen=True)
class Setting:
    model: str
    stiffness: float
    steps: float

    @property
    def key(self) -> str:
        return f"lammps_{self.model}_k{self.stiffness:.0e}_s{self.steps:g}".replace("+", "")

    @property
    def label(self) -> str:
        return f"{self.model} k={self.stiffness:.0e} s={self.steps:g}".replace("+0", "").replace("+", "")

    def overrides(self) -> dict:
        return {"lammps.normal_model": self.model, "lammps.stiffness": float(self.stiffness),
                "lammps.steps_per_contact": float(self.steps)}


# ----------------------------------------------------------------------------- statistics
def profile_errors(a: dict, b: dict, quantity: str, n_blocks_a: int, n_blocks_b: int) -> dict:
    """Errors of profile ``a`` against reference ``b`` for one quantity (module docstring).

    Returns ``max_abs_z``, ``z_bound``, ``chi2_dof``, ``rel`` (mean |rel. diff.|), ``sys``
    (noise-corrected rms relative difference), ``noise_rel`` (rms of the combined relative
    standard error) and ``bins``.
    """
    c = compare_quantity(a, b, quantity, n_blocks_a, n_blocks_b)
    qa, sa = np.asarray(a[quantity], float), np.asarray(a[f"{quantity}_err"], float)
    qb, sb = np.asarray(b[quantity], float), np.asarray(b[f"{quantity}_err"], float)
    ok = np.isfinite(c.deviation) & (qb != 0)
    if not ok.any():
        return {"max_abs_z": math.nan, "z_bound": math.nan, "chi2_dof": math.nan, "rel": math.nan,
                "sys": math.nan, "noise_rel": math.nan, "bins": 0}
    excess = ((qa - qb) ** 2 - sa ** 2 - sb ** 2)[ok] / qb[ok] ** 2
    noise = (sa ** 2 + sb ** 2)[ok] / qb[ok] ** 2
    return {"max_abs_z": c.max_abs_deviation, "z_bound": c.threshold,
            "chi2_dof": c.chi2 / c.dof if c.dof else math.nan,
            "rel": c.mean_abs_relative_difference,
            "sys": float(math.sqrt(max(0.0, excess.mean()))),
            "noise_rel": float(math.sqrt(noise.mean())), "bins": int(ok.sum())}


def wall_time_for_error(summary: dict, scene: Scene, relative_error: float, target: float) -> float:
    """Wall time [s] for a mean relative error bar ``target``, from one measured at this effort.

    Error bars scale as 1/sqrt(sampling time) (blocks longer than the correlation time),
    so the sampling time needed is T_s (relative_error / target)^2; the wall time scales
    with the simulated time, equilibration included once:
    wall (t_eq + T_needed) / (t_eq + T_s).
    """
    t_eq, t_s = scene.run.equilibration_time, scene.run.sampling_time
    needed = t_s * (relative_error / target) ** 2
    return float(summary["wall_time_s"] * (t_eq + needed) / (t_eq + t_s))


def runs_for_error(relative_error: float, target: float) -> int:
    """Independent runs whose mean has relative error bar ``target``: ceil((err / target)^2)."""
    return max(1, int(math.ceil((relative_error / target) ** 2 - 1e-9))) if math.isfinite(relative_error) else 0


class Ensemble:
    """K reference runs of one scene that differ only in the seed.

    The reference profile of a quantity is their mean; the standard deviation over the K
    runs (ddof = 1) is the noise sigma_i of *one* run at this effort, bin by bin.  It is
    used instead of the block errors because in a dense, cold gas the blocks can be
    shorter than the correlation time (see :meth:`block_error_check`); it is assumed to
    hold for a LAMMPS run of the same scene too (same physics, same effort).
    """

    def __init__(self, profiles: list[dict]):
        if len(profiles) < 3:
            raise ValueError("an ensemble needs at least 3 seeds (2 to compare leave-one-out)")
        self.profiles = profiles
        self.k = len(profiles)

    def _stack(self, quantity: str, leave_out: int | None = None) -> np.ndarray:
        return np.array([p[quantity] for i, p in enumerate(self.profiles) if i != leave_out], float)

    def sigma(self, quantity: str) -> np.ndarray:
        return self._stack(quantity).std(axis=0, ddof=1)

    def mean_relative_sigma(self, quantity: str) -> float:
        """Mean over bins of sigma_i / |mean_i|: the relative error bar of one run."""
        m, sg = self._stack(quantity).mean(axis=0), self.sigma(quantity)
        ok = np.isfinite(m) & np.isfinite(sg) & (m != 0)
        return float(np.mean(sg[ok] / np.abs(m[ok]))) if ok.any() else math.nan

    def errors(self, profiles: dict, quantity: str, leave_out: int | None = None, n_runs: int = 1) -> dict:
        """:func:`profile_errors` of a profile against the ensemble mean (without run ``leave_out``).

        The profile is one run (``n_runs = 1``) or the mean of ``n_runs`` runs: its error is
        sigma_i / sqrt(n_runs), the ensemble mean's sigma_i / sqrt(K'), K' the seeds in the
        mean; degrees of freedom K - 1 for both (Welch).
        """
        stack = self._stack(quantity, leave_out)
        sg = self.sigma(quantity)
        x = np.asarray(self.profiles[0]["x"], float)
        a = {"x": x, quantity: np.asarray(profiles[quantity], float), f"{quantity}_err": sg / math.sqrt(n_runs)}
        b = {"x": x, quantity: stack.mean(axis=0), f"{quantity}_err": sg / math.sqrt(len(stack))}
        return profile_errors(a, b, quantity, self.k, self.k)

    def block_error_check(self, quantity: str, n_blocks: int) -> dict:
        """Seed scatter against block errors: rms over bins of sigma_i / mean block error_i.

        About 1 when blocks are longer than the correlation time; above 1 when block errors
        underestimate the noise.
        """
        errs = np.array([p[f"{quantity}_err"] for p in self.profiles], float).mean(axis=0)
        sg = self.sigma(quantity)
        ok = np.isfinite(errs) & np.isfinite(sg) & (errs > 0)
        ratio = sg[ok] / errs[ok]
        return {"rms_ratio": float(np.sqrt(np.mean(ratio ** 2))) if ok.any() else math.nan,
                "seeds": self.k, "bins": int(ok.sum())}


def pareto_front(cost: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error, by cost."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    front, best = [], math.inf
    for i in ok[np.lexsort((error[ok], cost[ok]))]:
        if error[i] < best:
            front.append(int(i))
            best = error[i]
    return np.array(front, dtype=int)


# ----------------------------------------------------------------------------- plot
def plot_tradeoff(rows: list[dict], quantity: str = "density_ratio", floor: float | None = None,
                  ax=None):
    """Relative error of ``quantity`` against wall time, one point per LAMMPS run.

    The Pareto front (no cheaper run is more accurate) is drawn as a line; ``floor``, the
    same error between two reference seeds, as a dashed horizontal line.  Returns the Axes.
    """
    import matplotlib
    if ax is None:
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        _, ax = plt.subplots()
    runs = [r for r in rows if r["engine"] == "lammps" and r["status"] == "complete"]
    cost = np.array([r["wall_time_s"] for r in runs], float)
    err = np.array([r[f"{quantity}_rel"] for r in runs], float)
    for model, marker in (("hooke", "o"), ("hertz", "s")):
        sel = [i for i, r in enumerate(runs) if r["normal_model"] == model]
        if sel:
            ax.scatter(cost[sel], err[sel], marker=marker, label=model, zorder=3)
    for i, r in enumerate(runs):
        ax.annotate(f"{r['stiffness']:.0e}/{r['steps_per_contact']:g}".replace("+0", ""),
                    (cost[i], err[i]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    front = pareto_front(cost, err)
    if front.size:
        ax.plot(cost[front], err[front], "k-", lw=1, label="Pareto front", zorder=2)
    ref = [r for r in rows if r["key"] == "reference"]
    if ref:
        ax.axvline(ref[0]["wall_time_s"], color="g", ls=":", label="reference engine wall time")
    if floor is not None and math.isfinite(floor):
        ax.axhline(floor, color="grey", ls="--", label="noise floor (one reference seed against the others)")
    ax.set_xscale("log")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel(f"mean |relative error| of {quantity}")
    ax.legend(fontsize=7)
    return ax


# ----------------------------------------------------------------------------- runs
def _speed_scene(scene: Scene, events_per_time: float | None = None) -> Scene:
    """The short run of the speed comparison: from t = 0, about SPEED_RUN_EVENTS events.

    ``events_per_time`` (from the reference run) sets its length; 40 samples only, so that
    the sampling in Python does not dominate the interpreted run's wall time.
    """
    t = SPEED_RUN_SAMPLES * scene.run.sample_interval
    if events_per_time:
        t = min(max(t, SPEED_RUN_EVENTS / events_per_time), SPEED_RUN_MAX_TIME)
    return scene.with_overrides({"run.equilibration_time": 0.0, "run.sampling_time": t,
                                 "run.sample_interval": t / SPEED_RUN_SAMPLES, "run.blocks": 2},
                                source="tradeoff")


def _speed_run(scene: Scene, out: Path, interpreted: bool) -> dict:
    """A short reference run in its own process, compiled or with NUMBA_DISABLE_JIT=1."""
    task = RunTask("speed", scene, "reference", out)
    if run_state(task) == "complete":
        summary = RunDir(out).read_summary()
        if summary.get("compiled") == (not interpreted):
            return summary
    env = dict(os.environ)
    if interpreted:
        env["NUMBA_DISABLE_JIT"] = "1"
    else:
        env.pop("NUMBA_DISABLE_JIT", None)
    scene_path = out.parent / f".{out.name}.scene.toml"
    scene_path.parent.mkdir(parents=True, exist_ok=True)
    scene_path.write_text(scene.to_toml())
    proc = subprocess.run([sys.executable, "-m", "granlmp.cli", "run", str(scene_path), "--engine",
                           "reference", "--out", str(out), "--quiet"], env=env, capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"speed run failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
    return RunDir(out).read_summary()


def _refusal(scene: Scene) -> str | None:
    from granlmp.lammps import RunError, time_step
    try:
        time_step(scene)
    except RunError as err:
        return str(err)
    return None


def _row(key: str, engine: str, scene: Scene, **extra) -> dict:
    row = {"key": key, "engine": engine, "normal_model": "", "stiffness": math.nan,
           "steps_per_contact": math.nan, "tc": math.nan, "seed": scene.run.seed, "status": "",
           "message": "", "wall_time_s": math.nan, "atom_steps_per_second": math.nan,
           "collisions_per_second": math.nan, "timestep": math.nan, "max_overlap": math.nan,
           "restitution_effective": math.nan, "restitution_relative_error": math.nan,
           "tc_collision_fraction": math.nan, "wall_for_1pct_density_s": math.nan, "lammps_seeds": 0}
    for q in QUANTITIES:
        for m in ("max_abs_z", "chi2_dof", "rel", "sys"):
            row[f"{q}_{m}"] = math.nan
    row.update(extra)
    return row


def _fill_errors(row: dict, profiles: dict, ens: "Ensemble", leave_out: int | None = None,
                 n_runs: int = 1) -> None:
    for q in QUANTITIES:
        e = ens.errors(profiles, q, leave_out, n_runs)
        for m in ("max_abs_z", "chi2_dof", "rel", "sys"):
            row[f"{q}_{m}"] = e[m]
        row[f"{q}_z_bound"] = e["z_bound"]


def _fmt_pct(x) -> str:
    return "" if x is None or not math.isfinite(x) else f"{100 * x:.2f}%"


def main(args) -> int:
    """The command: ``args.scene``, ``args.out``, ``args.quick`` (and ``runs``, ``jobs``)."""
    scene = load_scene(args.scene)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(getattr(args, "runs", None) or out / "runs")
    jobs = int(getattr(args, "jobs", None) or 2)
    quick = bool(args.quick)
    grid = [Setting(*g) for g in (GRID_QUICK if quick else GRID_FULL)]
    if getattr(args, "settings", None):
        grid = parse_settings(args.settings)
    tcs = TC_QUICK if quick else TC_FULL
    n_seeds = SEEDS_QUICK if quick else SEEDS_FULL
    lammps_seeds = int(getattr(args, "lammps_seeds", None) or 1)
    if getattr(args, "seeds", None):
        if args.seeds < 3:
            raise SceneError("--seeds", f"{args.seeds} is too few for the seed scatter; allowed >= 3")
        n_seeds = args.seeds - 1
    log = print if not getattr(args, "quiet", False) else (lambda *a, **k: None)
    load_start = os.getloadavg()

    failures: dict[str, str] = {}

    def run_log(line: str) -> None:
        log(line)
        if " FAILED (exit " in line:
            key = line.split("] ", 1)[1].split(" (", 1)[0]
            failures[key] = line.split("): ", 1)[1] if "): " in line else line

    # ---- tasks
    tasks, scenes = [], {}
    scenes["reference"] = scene
    tasks.append(RunTask("reference", scene, "reference", runs_dir / "reference"))
    for k in range(1, n_seeds + 1):
        key = f"reference_seed{k + 1}"
        scenes[key] = scene.with_overrides({"run.seed": scene.run.seed + k}, source="tradeoff")
        tasks.append(RunTask(key, scenes[key], "reference", runs_dir / key))
    for tc in tcs:
        key = f"reference_tc{tc:g}"
        scenes[key] = scene.with_overrides({"reference.tc": float(tc)}, source="tradeoff")
        tasks.append(RunTask(key, scenes[key], "reference", runs_dir / key))
    refused = {}
    for s in grid:
        sc = scene.with_overrides(s.overrides(), source="tradeoff")
        scenes[s.key] = sc
        msg = _refusal(sc)
        if msg:
            refused[s.key] = msg
        else:
            tasks.append(RunTask(s.key, sc, "lammps", runs_dir / s.key))
            for j in range(1, lammps_seeds):
                key = f"{s.key}_seed{j + 1}"
                scenes[key] = sc.with_overrides({"run.seed": scene.run.seed + LAMMPS_SEED_OFFSET + j},
                                                source="tradeoff")
                tasks.append(RunTask(key, scenes[key], "lammps", runs_dir / key))
    started = time.monotonic()
    # a short compiled run first, so that no measured run pays for numba's compilation
    _speed_run(_speed_scene(scene), runs_dir / "speed_warmup", interpreted=False)
    n_new = sum(run_state(t) != "complete" for t in tasks)
    summaries = run_tasks(tasks, jobs=jobs, log=run_log)
    if "reference" not in summaries:
        raise SceneError("SCENE", f"the reference run failed: {failures.get('reference', '?')}", args.scene)
    nb = scene.run.blocks
    # ---- the reference ensemble: K seeds, their mean is the reference profile, their
    # scatter the noise of one run at this effort (module docstring)
    rows = []
    seed_keys = ["reference"] + [f"reference_seed{k + 1}" for k in range(1, n_seeds + 1)
                                 if f"reference_seed{k + 1}" in summaries]
    seed_profiles = [RunDir(runs_dir / k).read_profiles() for k in seed_keys]
    ens = Ensemble(seed_profiles)
    ref_sum = summaries["reference"]
    sigma_density = ens.mean_relative_sigma("density_ratio")
    ref_row = _row("reference", "reference", scene, status=ref_sum["status"],
                   wall_time_s=ref_sum["wall_time_s"], tc=scene.reference.tc,
                   collisions_per_second=ref_sum.get("collisions_per_second", math.nan),
                   tc_collision_fraction=ref_sum.get("tc_collisions_sampled", 0) /
                   max(ref_sum.get("collisions_sampled", 0), 1),
                   wall_for_1pct_density_s=wall_time_for_error(ref_sum, scene, sigma_density, TARGET_DENSITY_ERROR))
    rows.append(ref_row)
    floor = {q: [] for q in QUANTITIES}
    for j, key in enumerate(seed_keys):
        s = summaries[key]
        row = _row(key, "reference", scenes[key], status=s["status"], wall_time_s=s["wall_time_s"],
                   tc=scene.reference.tc, collisions_per_second=s.get("collisions_per_second", math.nan))
        _fill_errors(row, seed_profiles[j], ens, leave_out=j)
        if j:
            rows.append(row)
        else:  # the reference row itself carries its leave-one-out errors too
            for k in row:
                if k.endswith(("_rel", "_sys", "_max_abs_z", "_chi2_dof", "_z_bound")):
                    ref_row[k] = row[k]
        for q in QUANTITIES:
            floor[q].append(row[f"{q}_rel"])
    noise_floor = {q: float(np.mean(v)) if v else math.nan for q, v in floor.items()}
    scatter = {q: ens.block_error_check(q, nb) for q in QUANTITIES}
    # what the LAMMPS rows can resolve: one run (the seed floor), or the mean of
    # lammps_seeds runs, expected mean |noise| sqrt(2/pi) sigma sqrt(1/K_lammps + 1/K_ref)
    resolvable = dict(noise_floor) if lammps_seeds == 1 else {
        q: math.sqrt(2 / math.pi) * ens.mean_relative_sigma(q) * math.sqrt(1 / lammps_seeds + 1 / ens.k)
        for q in QUANTITIES}

    # ---- TC scan
    for tc in tcs:
        key = f"reference_tc{tc:g}"
        if key in summaries:
            s = summaries[key]
            row = _row(key, "reference", scenes[key], status=s["status"], wall_time_s=s["wall_time_s"], tc=tc,
                       collisions_per_second=s.get("collisions_per_second", math.nan),
                       tc_collision_fraction=s.get("tc_collisions_sampled", 0) / max(s.get("collisions_sampled") or 0, 1))
            _fill_errors(row, RunDir(runs_dir / key).read_profiles(), ens)
        else:
            row = _row(key, "reference", scenes[key], status="failed", tc=tc, message=failures.get(key, "failed"))
        rows.append(row)

    # ---- LAMMPS grid
    from granlmp.lammps import effective_restitution
    for s in grid:
        sc = scenes[s.key]
        base = dict(normal_model=s.model, stiffness=float(s.stiffness), steps_per_contact=float(s.steps))
        if s.key in refused:
            rows.append(_row(s.key, "lammps", sc, status="refused", message=refused[s.key], **base))
            continue
        if s.key not in summaries:
            rows.append(_row(s.key, "lammps", sc, status="failed", message=failures.get(s.key, "failed"), **base))
            continue
        sm = summaries[s.key]
        prof = RunDir(runs_dir / s.key).read_profiles()
        extra = [f"{s.key}_seed{j + 1}" for j in range(1, lammps_seeds) if f"{s.key}_seed{j + 1}" in summaries]
        if extra:  # the mean profile of the setting's seeds, compared as a mean of len(extra) + 1 runs
            members = [prof] + [RunDir(runs_dir / k).read_profiles() for k in extra]
            prof = {q: np.mean([m[q] for m in members], axis=0) for q in ("x",) + QUANTITIES}
        eff = effective_restitution(sc)
        row = _row(s.key, "lammps", sc, status=sm["status"], wall_time_s=sm["wall_time_s"],
                   lammps_seeds=1 + len(extra),
                   atom_steps_per_second=sm.get("atom_steps_per_second", math.nan),
                   timestep=sm.get("timestep", math.nan), max_overlap=sm.get("max_overlap", math.nan),
                   restitution_effective=eff["mean"], restitution_relative_error=eff["relative_error"],
                   wall_for_1pct_density_s=wall_time_for_error(sm, sc, sigma_density, TARGET_DENSITY_ERROR), **base)
        _fill_errors(row, prof, ens, n_runs=1 + len(extra))
        rows.append(row)

    # ---- compiled against interpreted
    short = _speed_scene(scene, ref_sum["events"] / ref_sum["simulated_time"])
    speed = {}
    for name, interp in (("compiled", False), ("interpreted", True)):
        sm = _speed_run(short, runs_dir / f"speed_{name}", interp)
        speed[name] = {"wall_time_s": sm["wall_time_s"], "simulated_time": sm["simulated_time"],
                       "kernel_seconds": sm.get("kernel_seconds"), "collisions": sm.get("collisions"),
                       "events": sm.get("events"),
                       "kernel_collisions_per_second": sm.get("kernel_collisions_per_second"),
                       "kernel_events_per_second": (sm["events"] / sm["kernel_seconds"]
                                                    if sm.get("kernel_seconds") else math.nan),
                       "compiled": sm.get("compiled")}

    load_end = os.getloadavg()
    result = _tables(scene, rows, noise_floor, scatter, speed, quick, args, load_start, load_end,
                     time.monotonic() - started, sigma_density, ens.k, (n_new, len(tasks)), resolvable,
                     lammps_seeds)
    _write_csv(out / "tradeoff.csv", rows)
    write_json(out / "tradeoff.json", result["json"])
    (out / "tradeoff.md").write_text(result["md"])
    _write_plot(out / "tradeoff.png", rows, noise_floor)
    log(f"wrote {out}/tradeoff.csv, tradeoff.md, tradeoff.png, tradeoff.json")
    return 0


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(keys)
        for r in rows:
            cells = []
            for k in keys:
                v = r.get(k, "")
                if isinstance(v, float):
                    cells.append(repr(v) if math.isfinite(v) else "")
                else:
                    cells.append(str(v))
            w.writerow(cells)


def _write_plot(path: Path, rows: list[dict], floor: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(QUANTITIES), figsize=(5 * len(QUANTITIES), 4))
    for ax, q in zip(axes, QUANTITIES):
        plot_tradeoff(rows, q, floor.get(q), ax=ax)
        ax.set_title(q)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_settings(text: str) -> list[Setting]:
    """``"hooke:1e5:15,hertz:1e5:5"`` -> settings (model:stiffness:steps per contact)."""
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        try:
            model, k, steps = parts[0], float(parts[1]), float(parts[2])
        except (IndexError, ValueError):
            raise SceneError("--settings", f"{item!r} is not model:stiffness:steps, e.g. hooke:1e5:15") from None
        if model not in ("hooke", "hertz") or len(parts) != 3:
            raise SceneError("--settings", f"{item!r}: model must be hooke or hertz (model:stiffness:steps)")
        out.append(Setting(model, k, steps))
    return out


def _command(args, quick: bool) -> str:
    return (f"granlmp tradeoff {args.scene} --out {args.out}" + (" --quick" if quick else "")
            + (f" --runs {args.runs}" if getattr(args, "runs", None) else "")
            + (f" --seeds {args.seeds}" if getattr(args, "seeds", None) else "")
            + (f" --lammps-seeds {args.lammps_seeds}" if getattr(args, "lammps_seeds", None) else "")
            + (f" --settings {args.settings}" if getattr(args, "settings", None) else ""))


def _cheapest(runs: list[dict], quantities, threshold: float) -> dict | None:
    ok = [r for r in runs if all(math.isfinite(r[f"{q}_sys"]) and r[f"{q}_sys"] < threshold for q in quantities)]
    return min(ok, key=lambda r: r["wall_time_s"]) if ok else None


def _tables(scene, rows, floor, scatter, speed, quick, args, load_start, load_end, elapsed,
            sigma_density, n_seeds, ran, resolvable, lammps_seeds) -> dict:
    runs = [r for r in rows if r["engine"] == "lammps" and r["status"] == "complete"]
    ref = rows[0]
    lines = [f"# Speed against accuracy: {scene.name}", "",
             f"Made by `{_command(args, quick)}` (module `granlmp.workflows.tradeoff`; do not edit by hand).", "",
             f"Scene: {scene.description or scene.name}. N = {scene.system.n_particles}, "
             f"{scene.system.length:g} x {scene.system.width:g}, rho/rho_c = {scene.density_ratio:.3f}, "
             f"area fraction {scene.area_fraction:.4f}, r = {scene.system.restitution:g}; every run: "
             f"equilibration {scene.run.equilibration_time:g}, sampling {scene.run.sampling_time:g} "
             f"(sample every {scene.run.sample_interval:g}, {scene.run.blocks} blocks), {scene.measure.bins} bins.",
             f"Machine: 2 cores shared with other jobs. Each run's wall time is the one measured when it ran; "
             f"this invocation ran {ran[0]} of the {ran[1]} runs (the others were complete and reused) in "
             f"{elapsed / 60:.1f} min, load average {load_start[0]:.1f} at its start and {load_end[0]:.1f} at its end; "
             "with other jobs on the cores, wall times are indicative to a factor ~1.5, atom-steps/s too.", ""]
    # reference and noise
    lines += ["## Reference engine, the reference profile and the noise floor", "",
              f"Reference run (tc = {scene.reference.tc:g}, seed {scene.run.seed}): wall time "
              f"{ref['wall_time_s']:.2f} s, {ref['collisions_per_second']:.3g} collisions/s.", "",
              f"The reference profile is the mean of {n_seeds} reference runs that differ only in the seed "
              "(the reference engine is cheap); the standard deviation over them is the noise of one run "
              "at this effort, used as the error of every single run (LAMMPS included) in the z and sys "
              "columns below. The noise floor is what a single reference run scores against the mean of "
              "the other seeds (leave one out), averaged over the seeds: a LAMMPS run cannot look "
              "better than that here, and a LAMMPS error at the floor means no systematic error was resolved.", "",
              "| quantity | noise floor: mean abs rel. diff., one seed against the others | seed scatter / block error (rms over bins; 1 = honest block errors) |",
              "| --- | --- | --- |"]
    for q in QUANTITIES:
        lines.append(f"| {q} | {_fmt_pct(floor[q])} | {fmt_cell(scatter[q]['rms_ratio'], '.2f')} |")
    lines += ["", "Where the seed scatter exceeds the block errors (ratio well above 1, with "
              f"{n_seeds} seeds the ratio itself is uncertain by ~{100 / math.sqrt(2 * (n_seeds - 1)):.0f}%), "
              "the blocks are shorter than the gas's correlation time and block errors would overstate "
              "every z; this is why the seed scatter is used.", ""]
    # grid table
    lines += ["## LAMMPS grid", "",
              "rel = mean |relative difference| over bins against the reference profile (seed mean); sys = noise-corrected "
              "rms relative difference (0: not resolved from noise); max|z| (errors from the seed scatter) against the Bonferroni bound "
              f"{fmt_cell(runs[0]['density_ratio_z_bound'] if runs else math.nan, '.2f')}. e_eff: effective "
              "restitution, head-on at relative speed 2 sqrt(T_w) at the run's time step, averaged over 16 "
              "contact phases; (e_eff - r)/(1 - r) beside it.", "",
              "| setting | status | wall [s] | Matom-steps/s | dt | max overlap [d] | (e_eff-r)/(1-r) | "
              + " | ".join(f"{NAMES[q]} rel / sys / max abs z" for q in QUANTITIES) + " |",
              "|" + " --- |" * (7 + len(QUANTITIES))]
    for r in rows:
        if r["engine"] != "lammps":
            continue
        label = Setting(r["normal_model"], r["stiffness"], r["steps_per_contact"]).label
        if r["status"] != "complete":
            lines.append(f"| {label} | {r['status']}: {r['message']} |" + " |" * (5 + len(QUANTITIES)))
            continue
        cells = [f"{_fmt_pct(r[f'{q}_rel'])} / {_fmt_pct(r[f'{q}_sys'])} / {fmt_cell(r[f'{q}_max_abs_z'], '.1f')}"
                 for q in QUANTITIES]
        lines.append(f"| {label} | complete | {r['wall_time_s']:.1f} | {r['atom_steps_per_second'] / 1e6:.2f} | "
                     f"{r['timestep']:.3g} | {r['max_overlap']:.3g} | {_fmt_pct(r['restitution_relative_error'])} | "
                     + " | ".join(cells) + " |")
    lines += ["", "`tradeoff.png`: rel against wall time, the Pareto front marked. Points at or below the "
              "noise floor are ranked by noise, so the front there is not a ranking of the settings.", ""]
    # settings table
    cols = [(NAMES[q], (q,)) for q in QUANTITIES] + [("all four", QUANTITIES)]
    table = {}
    if lammps_seeds > 1:
        lines += [f"Each LAMMPS row is the mean profile of {lammps_seeds} LAMMPS runs (seeds scene seed + "
                  f"{LAMMPS_SEED_OFFSET} + j beside the scene's), its error sigma / sqrt({lammps_seeds}); wall time "
                  "and overlap are those of one run. The noise such a mean shows against the reference mean, "
                  "sqrt(2/pi) sigma sqrt(1/K_lammps + 1/K_ref): "
                  + ", ".join(f"{q} {_fmt_pct(resolvable[q])}" for q in QUANTITIES)
                  + " (the floor of the table below).", ""]
    lines += ["## Settings for a required accuracy", "",
              "Cheapest completed setting (by wall time) whose noise-corrected systematic error `sys` is below "
              "the threshold, with its wall time. Where the threshold is below the noise floor, the "
              "measurement cannot certify it at this effort: the entry is marked *(floor X%)* and means "
              "\"no systematic error was resolved\", not \"the error is below the threshold\".", "",
              "| error below | " + " | ".join(c for c, _ in cols) + " |", "| --- |" + " --- |" * len(cols)]
    for th in THRESHOLDS:
        cells = []
        for name, qs in cols:
            best = _cheapest(runs, qs, th)
            fl = max(resolvable[q] for q in qs)
            note = f" *(floor {_fmt_pct(fl)})*" if math.isfinite(fl) and fl > th else ""
            if best is None:
                cells.append("none in the grid" + note)
                table[f"{name}@{th:g}"] = None
            else:
                label = Setting(best["normal_model"], best["stiffness"], best["steps_per_contact"]).label
                cells.append(f"{label}, {best['wall_time_s']:.1f} s{note}")
                table[f"{name}@{th:g}"] = {"setting": label, "key": best["key"], "wall_time_s": best["wall_time_s"],
                                           "unresolved": bool(note)}
        lines.append(f"| {th:.0%} | " + " | ".join(cells) + " |")
    lines.append("")
    # 1% density profile
    best1 = _cheapest(runs, ("density_ratio",), TARGET_DENSITY_ERROR)
    default_key = Setting("hooke", 1e5, 15).key
    default = next((r for r in runs if r["key"] == default_key), None)
    runs_needed = runs_for_error(sigma_density, TARGET_DENSITY_ERROR)
    lines += ["## Wall time for a 1% density profile", "",
              "From the error bar of one run's density profile at this effort (seed scatter, mean over bins "
              f"of sigma / rho: {_fmt_pct(sigma_density)}), assumed the same for both engines (same physics, "
              "same effort), two ways: a longer run, the error bar scaled as 1/sqrt(sampling time), "
              "equilibration counted once, wall time proportional to simulated time; or the mean of "
              f"independent runs like this one, ceil((error bar / 1%)^2) = {runs_needed} runs, each with "
              "its equilibration. The second holds whatever the correlation time; the first only once "
              "runs are much longer than it.", "",
              "| engine | setting | one run [s] | 1% by a longer run (1/sqrt(T)) | 1% by independent runs |",
              "| --- | --- | --- | --- | --- |"]
    lines.append(f"| reference | tc = {scene.reference.tc:g} | {ref['wall_time_s']:.3g} | "
                 f"{ref['wall_for_1pct_density_s']:.3g} s | {runs_needed * ref['wall_time_s']:.3g} s |")
    for lab, r in (("cheapest within 1% (density)", best1), ("default", default)):
        if r is not None:
            label = Setting(r["normal_model"], r["stiffness"], r["steps_per_contact"]).label
            lines.append(f"| LAMMPS, {lab} | {label} | {r['wall_time_s']:.3g} | {r['wall_for_1pct_density_s']:.3g} s | "
                         f"{runs_needed * r['wall_time_s']:.3g} s |")
    ratio_d = scatter["density_ratio"]["rms_ratio"]
    if math.isfinite(ratio_d) and ratio_d > 2:
        lines += ["", f"Caveat: here the seed scatter is {ratio_d:.1f}x the block errors, so the correlation time "
                  "of the density is not short against the sampling time; the error of a mean then falls "
                  "more slowly than 1/sqrt(time) until the run is much longer than the correlation time, "
                  "and the longer-run wall times are lower bounds (for both engines alike, so their ratio "
                  "stands); the independent-runs column is the one to use."]
    lines.append("")
    # TC scan
    lines += ["## Reference engine: the TC time", "",
              f"Runs at other `reference.tc` (same seed as the default tc = {scene.reference.tc:g} run), "
              "compared with the reference profile (seed mean) like any single run: errors at the noise "
              "floor mean no effect of tc resolved. With the same seed a run is identical to the default "
              "one until the first collision the TC rule treats differently (with no TC collision at all, "
              "identical throughout).", "",
              "| tc | status | wall [s] | TC collisions / collisions | "
              + " | ".join(f"{NAMES[q]} rel / max abs z" for q in QUANTITIES) + " |",
              "|" + " --- |" * (4 + len(QUANTITIES))]
    lines.append(f"| {scene.reference.tc:g} (default) | {ref['status']} | {ref['wall_time_s']:.2f} | "
                 f"{ref['tc_collision_fraction']:.2e} |" + " |" * len(QUANTITIES))
    tc_json = []
    for r in rows:
        if r["key"].startswith("reference_tc"):
            if r["status"] != "complete":
                lines.append(f"| {r['tc']:g} | {r['status']}: {r['message']} |" + " |" * (2 + len(QUANTITIES)))
            else:
                lines.append(f"| {r['tc']:g} | complete | {r['wall_time_s']:.2f} | {r['tc_collision_fraction']:.2e} | "
                             + " | ".join(f"{_fmt_pct(r[f'{q}_rel'])} / {fmt_cell(r[f'{q}_max_abs_z'], '.1f')}"
                                          for q in QUANTITIES) + " |")
            tc_json.append({k: r[k] for k in ("tc", "status", "message", "wall_time_s", "tc_collision_fraction")}
                           | {f"{q}_rel": r[f"{q}_rel"] for q in QUANTITIES}
                           | {f"{q}_max_abs_z": r[f"{q}_max_abs_z"] for q in QUANTITIES})
    lines.append("")
    # speed
    c, i = speed["compiled"], speed["interpreted"]
    ratio = (c["kernel_events_per_second"] / i["kernel_events_per_second"]
             if i["kernel_events_per_second"] else math.nan)
    lines += ["## Reference engine: compiled against interpreted", "",
              f"The same run from t = 0 (no equilibration, {speed['compiled']['simulated_time']:g} time units, about "
              f"{SPEED_RUN_EVENTS:,} events, {SPEED_RUN_SAMPLES} samples), each in its own process; interpreted = "
              "`NUMBA_DISABLE_JIT=1` (the same code in the Python interpreter). Wall time includes the start of "
              "the run (imports, initial state, outputs).", "",
              "| mode | wall [s] | events in the kernel | kernel events/s | kernel collisions/s |", "| --- | --- | --- | --- | --- |"]
    for name in ("compiled", "interpreted"):
        s = speed[name]
        lines.append(f"| {name} | {s['wall_time_s']:.2f} | {s['events']} | {fmt_cell(s['kernel_events_per_second'])} | "
                     f"{fmt_cell(s['kernel_collisions_per_second'])} |")
    lines += ["", f"Compiled is {ratio:.0f}x faster in the event loop.", ""]
    command = _command(args, quick)
    js = {"scene": scene.name, "command": command, "density_ratio": scene.density_ratio, "n_particles": scene.system.n_particles,
          "quick": quick, "noise_floor": floor, "lammps_seeds": lammps_seeds, "resolvable": resolvable, "block_error_check": scatter,
          "sampling_time": scene.run.sampling_time, "runs_for_1pct_density": runs_needed,
          "reference": {"wall_time_s": ref["wall_time_s"], "wall_for_1pct_density_s": ref["wall_for_1pct_density_s"],
                        "mean_density_error_bar": sigma_density, "collisions_per_second": ref["collisions_per_second"]},
          "settings_table": table,
          "cheapest_within_1pct_density": None if best1 is None else
          {"key": best1["key"], "setting": Setting(best1["normal_model"], best1["stiffness"],
                                                   best1["steps_per_contact"]).label,
           "wall_time_s": best1["wall_time_s"], "wall_for_1pct_density_s": best1["wall_for_1pct_density_s"],
           "density_sys": best1["density_ratio_sys"], "density_rel": best1["density_ratio_rel"]},
          "default": None if default is None else {k: default[k] for k in default},
          "cheapest_row": None if best1 is None else {k: best1[k] for k in best1},
          "tc_scan": tc_json, "speed": speed, "speed_ratio_kernel_events": ratio,
          "load_average": [load_start[0], load_end[0]]}
    return {"md": "\n".join(lines) + "\n", "json": js}


# ----------------------------------------------------------------------------- README of several outputs
def readme(dirs: list[str]) -> str:
    """The summary README of several ``granlmp tradeoff`` outputs (from their tradeoff.json)."""
    lines = ["# Speed against accuracy: LAMMPS settings measured against the exact engine", "",
             "Made by `python -m granlmp.workflows.tradeoff readme " + " ".join(dirs) + "` from the outputs of "
             "`granlmp tradeoff` (commands below; each `tradeoff.md` has the full tables, `tradeoff.csv` "
             "one row per run, `tradeoff.png` error against wall time with the Pareto front).", "",
             "Errors are against the mean of several reference seeds, with the noise of one run taken "
             "from the seed scatter; `sys` is the noise-corrected systematic relative error, and the "
             "noise floor (one reference seed against the others) is the smallest error this effort "
             "can resolve. Wall times were measured on 2 shared cores (load average in each tradeoff.md).", "",
             "| scene | rho/rho_c | N | sampling time | one run's density error bar | reference: one run [s], 1% density [s] | "
             "cheapest LAMMPS with density sys < 1% | its run [s], 1% density [s] | LAMMPS default (hooke 1e5, 15): run [s], "
             "density rel / sys, 1% density [s] | noise floor density / temperature / mfp / P_xx |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    choice, loaded = [], []
    for d in dirs:
        js = json.loads((Path(d) / "tradeoff.json").read_text())
        loaded.append(js)
        b = js["cheapest_within_1pct_density"] or {}
        fl = js["noise_floor"]
        df = js.get("default") or {}
        k = js["runs_for_1pct_density"]
        unresolved = js.get("resolvable", fl)["density_ratio"] > TARGET_DENSITY_ERROR
        ref = js["reference"]
        lines.append(f"| [{Path(d).name}]({Path(d).name}/tradeoff.md) ({js['scene']}"
                     f"{', ' + str(js['lammps_seeds']) + ' LAMMPS seeds per setting' if js.get('lammps_seeds', 1) > 1 else ''}) | "
                     f"{js['density_ratio']:.3f} | {js['n_particles']} | "
                     f"{js['sampling_time']:g} | {_fmt_pct(ref['mean_density_error_bar'])} | "
                     f"{ref['wall_time_s']:.2f}, {k * ref['wall_time_s']:.3g} | "
                     f"{b.get('setting', 'none')}{' (floor above 1%: not certified)' if unresolved and b else ''} | "
                     f"{fmt_cell(b.get('wall_time_s'), '.1f')}, {fmt_cell(k * b['wall_time_s'] if b else None, '.3g')} | "
                     f"{fmt_cell(df.get('wall_time_s'), '.1f')}, {_fmt_pct(df.get('density_ratio_rel'))} / "
                     f"{_fmt_pct(df.get('density_ratio_sys'))}, {fmt_cell(k * df['wall_time_s'] if df else None, '.3g')} | "
                     + " / ".join(_fmt_pct(fl.get(q)) for q in QUANTITIES) + " |")
        if df:
            ratio = df["wall_time_s"] / ref["wall_time_s"]
            choice.append(f"- {Path(d).name} (rho/rho_c {js['density_ratio']:.3f}, sampling {js['sampling_time']:g}): "
                          f"for a 1% density profile, {k} independent runs: the reference engine "
                          f"{k * ref['wall_time_s']:.3g} s, LAMMPS at its default {k * df['wall_time_s']:.3g} s "
                          f"({ratio:.0f}x longer)"
                          + (f", at its cheapest setting with no resolved density error ({b['setting']}) "
                             f"{k * b['wall_time_s']:.3g} s" if b else "") + ".")
    certified = []
    for d, js in zip(dirs, loaded):
        res = js.get("resolvable", js["noise_floor"])
        if js.get("lammps_seeds", 1) < 2:
            continue
        with open(Path(d) / "tradeoff.csv", newline="") as fh:
            rows_d = [r for r in csv.DictReader(fh) if r["engine"] == "lammps" and r["status"] == "complete"]
        for r in sorted(rows_d, key=lambda r: float(r["wall_time_s"])):
            name = Setting(r["normal_model"], float(r["stiffness"]), float(r["steps_per_contact"])).label
            verdict = ", ".join(f"{q} sys {_fmt_pct(float(r[f'{q}_sys']))} (resolvable {_fmt_pct(res[q])}, "
                                f"{'within' if float(r[f'{q}_sys']) <= max(res[q], TARGET_DENSITY_ERROR) else 'OUTSIDE'})"
                                for q in QUANTITIES)
            certified.append(f"- {Path(d).name}: {name} ({float(r['wall_time_s']):.1f} s a run, e_eff - r = "
                             f"{_fmt_pct(float(r['restitution_relative_error']))} of 1 - r): {verdict}")
    if not certified:
        certified = ["- no output here has several LAMMPS seeds per setting: no setting is certified at 1%"]
    lines += ["", "1% density: the number of independent runs like the measured one whose mean has a 1% error "
              "bar, ceil((error bar / 1%)^2), times the wall time of one run (each tradeoff.md also gives "
              "the 1/sqrt(T) extrapolation of one longer run)."]
    scaling, seen = [], set()
    for i, a in enumerate(loaded):
        for c in loaded[i + 1:]:
            pair = tuple(sorted((a["scene"], c["scene"])))
            if (a["n_particles"] == c["n_particles"] and abs(a["density_ratio"] - c["density_ratio"]) < 1e-9
                    and a["sampling_time"] != c["sampling_time"] and pair not in seen):
                seen.add(pair)
                ea, ec = a["reference"]["mean_density_error_bar"], c["reference"]["mean_density_error_bar"]
                p = math.log(ec / ea) / math.log(c["sampling_time"] / a["sampling_time"])
                scaling.append(f"- {a['scene']} and {c['scene']}: the density error bar of one run is "
                               f"{_fmt_pct(ea)} at sampling time {a['sampling_time']:g} and {_fmt_pct(ec)} at "
                               f"{c['sampling_time']:g}, so it scales as T^{p:.2f} (1/sqrt(T) would be T^-0.5): "
                               + ("a longer run does not reduce it at these times, the seed-to-seed differences "
                                  "are frozen in for longer than the runs; only independent runs average them out."
                                  if p > -0.25 else "consistent with averaging over the correlation time."))
    if scaling:
        lines += ["", "## Does the noise fall as 1/sqrt(sampling time)?", ""] + scaling
    lines += ["", "## Which engine", ""] + choice + [
        "", "At the same statistical error the reference engine is the faster one in every scene here, by "
        "the factors above (more in the dilute gas, where LAMMPS spends most of its steps on free flight). "
        "LAMMPS is the choice where the event-driven engine does not go: beyond one machine (MPI), or "
        "physics outside the hard-disk model. The 1%-profile wall times count independent runs, which "
        "holds whatever the correlation time. A single LAMMPS run carries the noise of one run (the floor), "
        "so an error of 1% is resolved only where each setting is the mean of several LAMMPS seeds "
        "(`--lammps-seeds`):", ""] + certified + ["",
        "## What the scene defaults rest on", "",
        "| scene | setting | (e_eff - r)/(1 - r) | max overlap [d] | "
        + " | ".join(f"{NAMES[q]} sys" for q in QUANTITIES) + " | wall [s] |",
        "|" + " --- |" * (5 + len(QUANTITIES))]
    for d in dirs:
        js = json.loads((Path(d) / "tradeoff.json").read_text())
        for label, r in (("default", js.get("default")), ("cheapest, density sys < 1%", js.get("cheapest_row"))):
            if r:
                lines.append(f"| {Path(d).name} | {label}: {Setting(r['normal_model'], r['stiffness'], r['steps_per_contact']).label} | "
                             f"{_fmt_pct(r['restitution_relative_error'])} | {fmt_cell(r['max_overlap'], '.3g')} | "
                             + " | ".join(_fmt_pct(r.get(f"{q}_sys")) for q in QUANTITIES)
                             + f" | {fmt_cell(r['wall_time_s'], '.1f')} |")
    resolved = []
    for d, js in zip(dirs, loaded):
        res = js.get("resolvable", js["noise_floor"])
        with open(Path(d) / "tradeoff.csv", newline="") as fh:
            for r in csv.DictReader(fh):
                if r["engine"] != "lammps" or r["status"] != "complete":
                    continue
                label = Setting(r["normal_model"], float(r["stiffness"]), float(r["steps_per_contact"])).label
                for q in QUANTITIES:
                    if q in ONE_NUMBER and js.get("lammps_seeds", 1) < 2:
                        continue
                    sys_q = float(r[f"{q}_sys"]) if r[f"{q}_sys"] else math.nan
                    if math.isfinite(sys_q) and sys_q > 2 * res[q]:
                        resolved.append(f"- {Path(d).name}{' (mean of ' + str(js.get('lammps_seeds')) + ' LAMMPS seeds)' if js.get('lammps_seeds', 1) > 1 else ''}: "
                                        f"{label}: {q} sys {_fmt_pct(sys_q)}, twice its resolvable error "
                                        f"{_fmt_pct(res[q])} or more")
    lines += ["", "Errors resolved (noise-corrected sys above twice what the measurement resolves):", ""]
    lines += resolved or ["- none"]
    multi = [Path(d).name for d, js in zip(dirs, loaded) if js.get("lammps_seeds", 1) > 1]
    lines += ["", "P_xx(x) is one number across the bins (momentum balance makes it the far-wall pressure at "
              "every x), so the offset of a single run is not averaged down over the bins the way a profile's "
              "noise is: its errors above count only from the means of several LAMMPS seeds ("
              + (", ".join(multi) or "none here") + "); a single-seed row's P_xx sys is the offset of one "
              "run, not a resolved error."]
    lines += ["", "Rule: a default changes only for a setting measured to be more accurate, or as accurate and "
              "cheaper where the measurement resolves the difference, and it must also meet the LAMMPS "
              "engine's single-collision requirement (tests/test_lammps_engine.py: mean restitution error "
              "below 1.5% of (1 - r) and every contact phase within 8% at r = 0.99). The default (hooke, "
              "k = 1e5, 15 steps per contact) "
              + ("shows no resolved profile error in any output here"
                 if not any("hooke k=1e5 s=15:" in line for line in resolved)
                 else "shows the resolved errors listed above")
              + " and meets the requirement (+0.36%, -6.3% .. +6.7% at r = 0.99, docs/lammps_engine.md). "
              "Cheaper settings that pass the multi-seed check above (where listed: within the resolvable "
              "errors in all four quantities) are the user's choice when speed matters; they are not the "
              "default where their single collisions fail the requirement (10 steps: -20% .. +20% of "
              "(1 - r) at r = 0.99; 5 steps: velocity Verlet near its limit), so the defaults stay "
              "hooke, 1e5, 15. For tc see each tradeoff.md: in the dense scene tc = 1e-4 shifts the "
              "temperature and mean free path by ~20%, 1e-5 and below stay at the noise floor; in the "
              "dilute scene no TC collision happens at any tc.",
              "", "## Commands", ""]
    lines += [f"- `{json.loads((Path(d) / 'tradeoff.json').read_text()).get('command', '?')}`" for d in dirs]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "readme":
        sys.stdout.write(readme(sys.argv[2:]))
    else:
        print("usage: python -m granlmp.workflows.tradeoff readme DIR ...  (the command is `granlmp tradeoff`)",
              file=sys.stderr)
        sys.exit(2)
