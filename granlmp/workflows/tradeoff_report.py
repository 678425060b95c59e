"""The markdown of ``granlmp tradeoff``: the tables of one output, and the README of several.

:func:`tables` renders one measurement (:class:`Measurement`, made by
:func:`granlmp.workflows.tradeoff.main`) as ``tradeoff.md`` and the numbers of its tables as
``tradeoff.json``; :func:`readme` reads several such outputs back and writes their summary::

    python -m granlmp.workflows.tradeoff_report readme DIR ... > docs/tradeoff/README.md
"""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from granlmp.analysis.stats.agreement import verdict
from granlmp.analysis.stats.ensemble import runs_for_error
from granlmp.rundir import write_text
from granlmp.scene import Scene
from granlmp.workflows.markdown import fmt_cell, fmt_pct, table_head
from granlmp.workflows.tradeoff_grid import (DEFAULT_SETTING, LAMMPS_SEED_OFFSET, NAMES, ONE_NUMBER,
                                             QUANTITIES, SPEED_RUN_EVENTS, SPEED_RUN_SAMPLES,
                                             TARGET_DENSITY_ERROR, THRESHOLDS, Setting)


@dataclass
class Measurement:
    """What one ``granlmp tradeoff`` measured, as its tables show it.

    ``rows``: one dict per run (the reference run first, then its other seeds, the TC scan
    and the LAMMPS grid), the columns of ``tradeoff.csv``.  ``noise_floor``, ``resolvable``:
    per quantity, the relative error one reference seed scores against the others, and the
    one the LAMMPS rows can resolve.  ``block_check``: per quantity,
    :meth:`granlmp.analysis.stats.ensemble.Ensemble.block_error_check`.  ``speed``: the compiled and the
    interpreted run.  ``sigma_density``: the relative density error bar of one run.
    ``ran``: (runs made by this invocation, runs in all).  ``elapsed`` [s].  ``load``: load
    average at the start and at the end.
    """

    scene: Scene
    command: str
    quick: bool
    rows: list[dict]
    noise_floor: dict
    block_check: dict
    resolvable: dict
    speed: dict
    sigma_density: float
    n_seeds: int
    lammps_seeds: int
    ran: tuple[int, int]
    elapsed: float
    load: tuple[float, float]

    @property
    def lammps_runs(self) -> list[dict]:
        """The completed LAMMPS rows."""
        return [r for r in self.rows if r["engine"] == "lammps" and r["status"] == "complete"]


def _number(value) -> float:
    """A row cell as a float (rows are numbers, or the text of tradeoff.csv); NaN when empty."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def verdict_at(row: dict, quantity: str, threshold: float) -> str:
    """The verdict (:func:`granlmp.analysis.stats.agreement.verdict`) of one row's interval of D for one
    quantity against a relative tolerance; ``unresolved`` where the row has no interval."""
    return verdict(_number(row.get(f"{quantity}_D_lo")), _number(row.get(f"{quantity}_D_hi")), threshold)


def cheapest(runs: list[dict], quantities, threshold: float) -> dict | None:
    """The run of least wall time that is ``within`` ``threshold`` in every quantity."""
    ok = [r for r in runs if all(verdict_at(r, q, threshold) == "within" for q in quantities)]
    return min(ok, key=lambda r: _number(r["wall_time_s"])) if ok else None


# ----------------------------------------------------------------------------- one output
def tables(m: Measurement) -> dict:
    """``{"md": tradeoff.md, "json": the numbers of its tables}``."""
    runs = m.lammps_runs
    best1 = cheapest(runs, ("density_ratio",), TARGET_DENSITY_ERROR)
    default = next((r for r in runs if r["key"] == DEFAULT_SETTING.key), None)
    runs_needed = runs_for_error(m.sigma_density, TARGET_DENSITY_ERROR)
    settings_lines, settings_table = _settings_section(m, runs)
    lines = (_head(m) + _noise_section(m) + _grid_section(m, runs) + settings_lines
             + _one_percent_section(m, best1, default, runs_needed) + _tc_section(m) + _speed_section(m))
    js = {"scene": m.scene.name, "command": m.command, "density_ratio": m.scene.density_ratio,
          "n_particles": m.scene.system.n_particles, "quick": m.quick, "noise_floor": m.noise_floor,
          "lammps_seeds": m.lammps_seeds, "resolvable": m.resolvable, "block_error_check": m.block_check,
          "sampling_time": m.scene.run.sampling_time, "runs_for_1pct_density": runs_needed,
          "reference": _reference_json(m), "settings_table": settings_table,
          "cheapest_within_1pct_density": None if best1 is None else _cheapest_json(best1),
          "default": None if default is None else {k: default[k] for k in default},
          "cheapest_row": None if best1 is None else {k: best1[k] for k in best1},
          "tc_scan": _tc_json(m.rows), "speed": m.speed, "speed_ratio_kernel_events": _speed_ratio(m.speed),
          "load_average": list(m.load)}
    return {"md": "\n".join(lines) + "\n", "json": js}


def _head(m: Measurement) -> list[str]:
    scene = m.scene
    return [f"# Speed against accuracy: {scene.name}", "",
            f"Made by `{m.command}` (module `granlmp.workflows.tradeoff`; do not edit by hand).", "",
            f"Scene: {scene.description or scene.name}. N = {scene.system.n_particles}, "
            f"{scene.system.length:g} x {scene.system.width:g}, rho/rho_c = {scene.density_ratio:.3f}, "
            f"area fraction {scene.area_fraction:.4f}, r = {scene.system.restitution:g}; every run: "
            f"equilibration {scene.run.equilibration_time:g}, sampling {scene.run.sampling_time:g} "
            f"(sample every {scene.run.sample_interval:g}, {scene.run.blocks} blocks), {scene.measure.bins} bins.",
            f"Machine: 2 cores shared with other jobs. Each run's wall time is the one measured when it ran; "
            f"this invocation ran {m.ran[0]} of the {m.ran[1]} runs (the others were complete and reused) in "
            f"{m.elapsed / 60:.1f} min, load average {m.load[0]:.1f} at its start and {m.load[1]:.1f} at its end; "
            "with other jobs on the cores, wall times are indicative to a factor ~1.5, atom-steps/s too.", ""]


def _noise_section(m: Measurement) -> list[str]:
    ref = m.rows[0]
    lines = ["## Reference engine, the reference profile and the noise floor", "",
             f"Reference run (tc = {m.scene.reference.tc:g}, seed {m.scene.run.seed}): wall time "
             f"{ref['wall_time_s']:.2f} s, {ref['collisions_per_second']:.3g} collisions/s.", "",
             f"The reference profile is the mean of {m.n_seeds} reference runs that differ only in the seed "
             "(the reference engine is cheap); the standard deviation over them is the noise of one run "
             "at this effort, used as the error of every single run (LAMMPS included) in the z and sys "
             "columns below. The noise floor is what a single reference run scores against the mean of "
             "the other seeds (leave one out), averaged over the seeds: a LAMMPS run cannot look "
             "better than that here, and a LAMMPS error at the floor means no systematic error was resolved.", "",
             *table_head("quantity", "noise floor: mean abs rel. diff., one seed against the others",
                         "seed scatter / block error (rms over bins; 1 = honest block errors)")]
    for q in QUANTITIES:
        lines.append(f"| {q} | {fmt_pct(m.noise_floor[q])} | {fmt_cell(m.block_check[q]['rms_ratio'], '.2f')} |")
    lines += ["", "Where the seed scatter exceeds the block errors (ratio well above 1, with "
              f"{m.n_seeds} seeds the ratio itself is uncertain by ~{100 / math.sqrt(2 * (m.n_seeds - 1)):.0f}%), "
              "the blocks are shorter than the gas's correlation time and block errors would overstate "
              "every z; this is why the seed scatter is used.", ""]
    return lines


def _grid_row(r: dict) -> str:
    label = Setting.of_row(r).label
    if r["status"] != "complete":
        return f"| {label} | {r['status']}: {r['message']} |" + " |" * (5 + len(QUANTITIES))
    cells = [f"{fmt_pct(r[f'{q}_rel'])} / {fmt_pct(r[f'{q}_sys'])} / {fmt_cell(r[f'{q}_max_abs_z'], '.1f')}"
             for q in QUANTITIES]
    return (f"| {label} | complete | {r['wall_time_s']:.1f} | {r['atom_steps_per_second'] / 1e6:.2f} | "
            f"{r['timestep']:.3g} | {r['max_overlap']:.3g} | {fmt_pct(r['restitution_relative_error'])} | "
            + " | ".join(cells) + " |")


def _grid_section(m: Measurement, runs: list[dict]) -> list[str]:
    lines = ["## LAMMPS grid", "",
             "rel = mean |relative difference| over bins against the reference profile (seed mean); sys = noise-corrected "
             "rms relative difference (0: not resolved from noise); max|z| (errors from the seed scatter) against the Bonferroni bound "
             f"{fmt_cell(runs[0]['density_ratio_z_bound'] if runs else math.nan, '.2f')}. e_eff: effective "
             "restitution, head-on at relative speed 2 sqrt(T_w) at the run's time step, averaged over 16 "
             "contact phases; (e_eff - r)/(1 - r) beside it.", "",
             *table_head("setting", "status", "wall [s]", "Matom-steps/s", "dt", "max overlap [d]", "(e_eff-r)/(1-r)",
                         *(f"{NAMES[q]} rel / sys / max abs z" for q in QUANTITIES))]
    lines += [_grid_row(r) for r in m.rows if r["engine"] == "lammps"]
    lines += ["", "`tradeoff.png`: |D| of each quantity against wall time per LAMMPS run (bars: its 90% interval), "
              "validate's tolerance shaded, the Pareto front dashed, the default setting ringed, the exact engine's "
              "wall time dotted; each setting numbered, the legend giving its setting and cost.", ""]
    return lines


def _half_width(row: dict, quantities) -> float:
    """The largest half-width of the rows' intervals of D over ``quantities``."""
    return max((_number(row.get(f"{q}_D_hi")) - _number(row.get(f"{q}_D_lo"))) / 2 for q in quantities)


def _settings_cell(runs: list[dict], quantities, threshold: float) -> tuple[str, dict | None]:
    """One cell of the settings table and its JSON entry: the cheapest setting within the
    threshold; else, where some setting is not outside, "unresolved at this effort" with the
    cheapest such setting and its interval's half-width; else "none in the grid"."""
    best = cheapest(runs, quantities, threshold)
    if best is not None:
        label = Setting.of_row(best).label
        return (f"{label}, {best['wall_time_s']:.1f} s",
                {"setting": label, "key": best["key"], "wall_time_s": best["wall_time_s"], "verdict": "within"})
    open_ = [r for r in runs if not any(verdict_at(r, q, threshold) == "outside" for q in quantities)]
    if not open_:
        return "none in the grid: every setting outside", {"verdict": "outside"}
    r = min(open_, key=lambda r: _number(r["wall_time_s"]))
    label = Setting.of_row(r).label
    return (f"*unresolved at this effort* (cheapest not outside: {label}, interval half-width "
            f"{fmt_pct(_half_width(r, quantities))})",
            {"setting": label, "key": r["key"], "wall_time_s": r["wall_time_s"], "verdict": "unresolved",
             "half_width": _half_width(r, quantities)})


def _settings_section(m: Measurement, runs: list[dict]) -> tuple[list[str], dict]:
    """The settings for 1% / 3% / 10%, with the note on LAMMPS seed means before it; and its JSON."""
    cols = [(NAMES[q], (q,)) for q in QUANTITIES] + [("all four", QUANTITIES)]
    lines, table = [], {}
    if m.lammps_seeds > 1:
        lines += [f"Each LAMMPS row is the mean profile of {m.lammps_seeds} LAMMPS runs (seeds scene seed + "
                  f"{LAMMPS_SEED_OFFSET} + j beside the scene's), its error sigma / sqrt({m.lammps_seeds}); wall time "
                  "and overlap are those of one run. The noise such a mean shows against the reference mean, "
                  "sqrt(2/pi) sigma sqrt(1/K_lammps + 1/K_ref): "
                  + ", ".join(f"{q} {fmt_pct(m.resolvable[q])}" for q in QUANTITIES)
                  + " (the floor of the table below).", ""]
    lines += ["## Settings for a required accuracy", "",
              "Cheapest completed setting (by wall time) that is *within* the tolerance, with its wall time: the "
              "verdict of `granlmp validate` (granlmp.analysis.stats.agreement): D = (LAMMPS - reference) / reference, the "
              "per-run weighted mean over the bins (for the density, whose level N fixes, its tilt across the "
              "box), with its 90% interval against the reference seeds (a single "
              "LAMMPS run takes the reference seeds' scatter as its error), whose whole interval lies inside "
              "± the tolerance. Where no setting is within and some are not outside, the interval is wider than "
              "the tolerance allows at this effort: the entry says *unresolved at this effort*, not agreement. "
              "Columns D, D_lo, D_hi of tradeoff.csv hold each row's difference and interval.", "",
              *table_head("tolerance", *(c for c, _ in cols))]
    for th in THRESHOLDS:
        cells = []
        for name, qs in cols:
            cell, table[f"{name}@{th:g}"] = _settings_cell(runs, qs, th)
            cells.append(cell)
        lines.append(f"| {th:.0%} | " + " | ".join(cells) + " |")
    lines.append("")
    return lines, table


def _one_percent_section(m: Measurement, best1: dict | None, default: dict | None, runs_needed: int) -> list[str]:
    ref = m.rows[0]
    lines = ["## Wall time for a 1% density profile", "",
             "From the error bar of one run's density profile at this effort (seed scatter, mean over bins "
             f"of sigma / rho: {fmt_pct(m.sigma_density)}), assumed the same for both engines (same physics, "
             "same effort), two ways: a longer run, the error bar scaled as 1/sqrt(sampling time), "
             "equilibration counted once, wall time proportional to simulated time; or the mean of "
             f"independent runs like this one, ceil((error bar / 1%)^2) = {runs_needed} runs, each with "
             "its equilibration. The second holds whatever the correlation time; the first only once "
             "runs are much longer than it.", "",
             *table_head("engine", "setting", "one run [s]", "1% by a longer run (1/sqrt(T))",
                         "1% by independent runs"),
             f"| reference | tc = {m.scene.reference.tc:g} | {ref['wall_time_s']:.3g} | "
             f"{ref['wall_for_1pct_density_s']:.3g} s | {runs_needed * ref['wall_time_s']:.3g} s |"]
    for lab, r in (("cheapest within 1% (density)", best1), ("default", default)):
        if r is not None:
            lines.append(f"| LAMMPS, {lab} | {Setting.of_row(r).label} | {r['wall_time_s']:.3g} | "
                         f"{r['wall_for_1pct_density_s']:.3g} s | {runs_needed * r['wall_time_s']:.3g} s |")
    ratio_d = m.block_check["density_ratio"]["rms_ratio"]
    if math.isfinite(ratio_d) and ratio_d > 2:
        lines += ["", f"Caveat: here the seed scatter is {ratio_d:.1f}x the block errors, so the correlation time "
                  "of the density is not short against the sampling time; the error of a mean then falls "
                  "more slowly than 1/sqrt(time) until the run is much longer than the correlation time, "
                  "and the longer-run wall times are lower bounds (for both engines alike, so their ratio "
                  "stands); the independent-runs column is the one to use."]
    lines.append("")
    return lines


def _tc_rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["key"].startswith("reference_tc")]


def _tc_section(m: Measurement) -> list[str]:
    ref = m.rows[0]
    lines = ["## Reference engine: the TC time", "",
             f"Runs at other `reference.tc` (same seed as the default tc = {m.scene.reference.tc:g} run), "
             "compared with the reference profile (seed mean) like any single run: errors at the noise "
             "floor mean no effect of tc resolved. With the same seed a run is identical to the default "
             "one until the first collision the TC rule treats differently (with no TC collision at all, "
             "identical throughout).", "",
             *table_head("tc", "status", "wall [s]", "TC collisions / collisions",
                         *(f"{NAMES[q]} rel / max abs z" for q in QUANTITIES)),
             f"| {m.scene.reference.tc:g} (default) | {ref['status']} | {ref['wall_time_s']:.2f} | "
             f"{ref['tc_collision_fraction']:.2e} |" + " |" * len(QUANTITIES)]
    for r in _tc_rows(m.rows):
        if r["status"] != "complete":
            lines.append(f"| {r['tc']:g} | {r['status']}: {r['message']} |" + " |" * (2 + len(QUANTITIES)))
        else:
            lines.append(f"| {r['tc']:g} | complete | {r['wall_time_s']:.2f} | {r['tc_collision_fraction']:.2e} | "
                         + " | ".join(f"{fmt_pct(r[f'{q}_rel'])} / {fmt_cell(r[f'{q}_max_abs_z'], '.1f')}"
                                      for q in QUANTITIES) + " |")
    lines.append("")
    return lines


def _tc_json(rows: list[dict]) -> list[dict]:
    return [{k: r[k] for k in ("tc", "status", "message", "wall_time_s", "tc_collision_fraction")}
            | {f"{q}_rel": r[f"{q}_rel"] for q in QUANTITIES}
            | {f"{q}_max_abs_z": r[f"{q}_max_abs_z"] for q in QUANTITIES} for r in _tc_rows(rows)]


def _speed_ratio(speed: dict) -> float:
    """Kernel events per second, compiled over interpreted."""
    c, i = speed["compiled"], speed["interpreted"]
    return c["kernel_events_per_second"] / i["kernel_events_per_second"] if i["kernel_events_per_second"] else math.nan


def _speed_section(m: Measurement) -> list[str]:
    speed = m.speed
    lines = ["## Reference engine: compiled against interpreted", "",
             f"The same run from t = 0 (no equilibration, {speed['compiled']['simulated_time']:g} time units, about "
             f"{SPEED_RUN_EVENTS:,} events, {SPEED_RUN_SAMPLES} samples), each in its own process; interpreted = "
             "`NUMBA_DISABLE_JIT=1` (the same code in the Python interpreter). Wall time includes the start of "
             "the run (imports, initial state, outputs).", "",
             *table_head("mode", "wall [s]", "events in the kernel", "kernel events/s", "kernel collisions/s")]
    for name in ("compiled", "interpreted"):
        s = speed[name]
        lines.append(f"| {name} | {s['wall_time_s']:.2f} | {s['events']} | {fmt_cell(s['kernel_events_per_second'])} | "
                     f"{fmt_cell(s['kernel_collisions_per_second'])} |")
    lines += ["", f"Compiled is {_speed_ratio(speed):.0f}x faster in the event loop.", ""]
    return lines


def _reference_json(m: Measurement) -> dict:
    ref = m.rows[0]
    return {"wall_time_s": ref["wall_time_s"], "wall_for_1pct_density_s": ref["wall_for_1pct_density_s"],
            "mean_density_error_bar": m.sigma_density, "collisions_per_second": ref["collisions_per_second"]}


def _cheapest_json(best1: dict) -> dict:
    return {"key": best1["key"], "setting": Setting.of_row(best1).label, "wall_time_s": best1["wall_time_s"],
            "wall_for_1pct_density_s": best1["wall_for_1pct_density_s"],
            "density_sys": best1["density_ratio_sys"], "density_rel": best1["density_ratio_rel"]}


# ----------------------------------------------------------------------------- README of several outputs
@dataclass
class _Output:
    """One ``granlmp tradeoff`` output directory: its name, tradeoff.json and completed LAMMPS rows."""

    dir: str
    js: dict

    @property
    def name(self) -> str:
        return Path(self.dir).name

    @property
    def lammps_seeds(self) -> int:
        return self.js.get("lammps_seeds", 1)

    @property
    def resolvable(self) -> dict:
        return self.js.get("resolvable", self.js["noise_floor"])

    @property
    def has_verdicts(self) -> bool:
        """Whether the output was made with the verdicts (its settings table says within /
        outside / unresolved); an older one picked settings by ``sys`` below the threshold."""
        return any(isinstance(c, dict) and "verdict" in c for c in self.js.get("settings_table", {}).values())

    def lammps_rows(self) -> list[dict]:
        """The completed LAMMPS rows of tradeoff.csv (text cells), in file order."""
        with open(Path(self.dir) / "tradeoff.csv", newline="") as fh:
            return [r for r in csv.DictReader(fh) if r["engine"] == "lammps" and r["status"] == "complete"]


def readme(dirs: list[str]) -> str:
    """The summary README of several ``granlmp tradeoff`` outputs (from their tradeoff.json; an
    answer's output, with answer.json only, by its answer line)."""
    answers = [d for d in dirs if (Path(d) / "answer.json").exists() and not (Path(d) / "tradeoff.json").exists()]
    outputs = [_Output(d, json.loads((Path(d) / "tradeoff.json").read_text())) for d in dirs if d not in answers]
    resolved = _resolved_errors(outputs)
    lines = (_readme_head(dirs)[:-2] + _answers(answers) + _readme_head(dirs)[-2:]
             + [_summary_row(o) for o in outputs] + ["", _ONE_PERCENT_NOTE]
             + _noise_scaling(outputs) + _which_engine(outputs) + _defaults_table(outputs)
             + ["", "Errors resolved (noise-corrected sys above twice what the measurement resolves):", ""]
             + (resolved or ["- none"]) + _pxx_note(outputs) + _rule(resolved)
             + ["", "## Commands", ""] + [f"- `{o.js.get('command', '?')}`" for o in outputs])
    return "\n".join(lines) + "\n"


def _answers(dirs: list[str]) -> list[str]:
    """The answers (``granlmp tradeoff --tolerance --budget``), each its answer line and command."""
    if not dirs:
        return []
    lines = ["## The answer: the cheapest setting within tolerances, decided within a budget", ""]
    for d in dirs:
        js = json.loads((Path(d) / "answer.json").read_text())
        lines.append(f"- [{Path(d).name}]({Path(d).name}/tradeoff.md): {js['line']} (`{js['command']}`)")
        if rl := js.get("run_length"):
            exp = "; ".join(f"{f}x {v['seconds'] / 60:.2g} min" if v["seconds"] is not None else f"{f}x not within the looks"
                            for f, v in rl["expected"].items())
            lines.append(f"  - run length: every LAMMPS run sampled {rl['lammps_sampling_time']:g} ({rl['factor']:g}x the scene's), "
                         f"chosen before any LAMMPS run by the expected wall time to resolve an exactly agreeing setting: {exp}")
    return lines + ["", "## The fixed grid", ""]


_ONE_PERCENT_NOTE = ("1% density: the number of independent runs like the measured one whose mean has a 1% error bar, "
                     "ceil((error bar / 1%)^2), times the wall time of one run (each tradeoff.md also gives the "
                     "1/sqrt(T) extrapolation of one longer run).")


def _readme_head(dirs: list[str]) -> list[str]:
    return ["# Speed against accuracy: LAMMPS settings measured against the exact engine", "",
            "Made by `python -m granlmp.workflows.tradeoff_report readme " + " ".join(dirs) + "` from the outputs of "
            "`granlmp tradeoff` (commands below; each `tradeoff.md` has the full tables, `tradeoff.csv` "
            "one row per run, `tradeoff.png` error against wall time with the Pareto front).", "",
            "Errors are against the mean of several reference seeds, with the noise of one run taken "
            "from the seed scatter; `sys` is the noise-corrected systematic relative error, and the "
            "noise floor (one reference seed against the others) is the smallest error this effort "
            "can resolve. Wall times were measured on 2 shared cores (load average in each tradeoff.md).", "",
            "| scene | rho/rho_c | N | sampling time | one run's density error bar | reference: one run [s], 1% density [s] | "
            "cheapest LAMMPS within 1% in density | its run [s], 1% density [s] | LAMMPS default (hooke 1e5, 15): run [s], "
            "density rel / sys, 1% density [s] | noise floor density / temperature / mfp / P_xx |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]


def _summary_row(o: _Output) -> str:
    js = o.js
    b = js["cheapest_within_1pct_density"] or {}
    fl = js["noise_floor"]
    df = js.get("default") or {}
    k = js["runs_for_1pct_density"]
    cell = js.get("settings_table", {}).get(f"{NAMES['density_ratio']}@{TARGET_DENSITY_ERROR:g}") or {}
    best = b.get("setting") or ("unresolved at this effort" if cell.get("verdict") == "unresolved" else "none")
    if not o.has_verdicts:
        best += " (sys below 1%, an output made before the verdicts: regenerate it)"
    ref = js["reference"]
    return (f"| [{o.name}]({o.name}/tradeoff.md) ({js['scene']}"
            f"{', ' + str(js['lammps_seeds']) + ' LAMMPS seeds per setting' if o.lammps_seeds > 1 else ''}) | "
            f"{js['density_ratio']:.3f} | {js['n_particles']} | "
            f"{js['sampling_time']:g} | {fmt_pct(ref['mean_density_error_bar'])} | "
            f"{ref['wall_time_s']:.2f}, {k * ref['wall_time_s']:.3g} | "
            f"{best} | "
            + (f"{fmt_cell(b.get('wall_time_s'), '.1f')}, {fmt_cell(k * b['wall_time_s'], '.3g')} | " if b else "- | ")
            + (f"{fmt_cell(df.get('wall_time_s'), '.1f')}, {fmt_pct(df.get('density_ratio_rel'))} / "
               f"{fmt_pct(df.get('density_ratio_sys'))}, {fmt_cell(k * df['wall_time_s'], '.3g')} | "
               if df else "not among the settings | ")
            + " / ".join(fmt_pct(fl.get(q)) for q in QUANTITIES) + " |")


def _choice(o: _Output) -> str | None:
    """The 1%-density wall time of each engine in one output; None without the default setting."""
    js = o.js
    b = js["cheapest_within_1pct_density"] or {}
    df = js.get("default") or {}
    k = js["runs_for_1pct_density"]
    ref = js["reference"]
    if not df:
        return None
    ratio = df["wall_time_s"] / ref["wall_time_s"]
    return (f"- {o.name} (rho/rho_c {js['density_ratio']:.3f}, sampling {js['sampling_time']:g}): "
            f"for a 1% density profile, {k} independent runs: the reference engine "
            f"{k * ref['wall_time_s']:.3g} s, LAMMPS at its default {k * df['wall_time_s']:.3g} s "
            f"({ratio:.0f}x longer)"
            + (f", at its cheapest setting {'within 1% in density' if o.has_verdicts else 'with density sys below 1%'}"
               f" ({b['setting']}) "
               f"{k * b['wall_time_s']:.3g} s" if b else "") + ".")


def tightest_verdict(row: dict, quantity: str) -> str:
    """"within 1%" at the tightest of :data:`THRESHOLDS` the row is within; else its verdict
    at the loosest ("outside 10%", "unresolved at 10%")."""
    for th in THRESHOLDS:
        if verdict_at(row, quantity, th) == "within":
            return f"within {th:.0%}"
    v = verdict_at(row, quantity, THRESHOLDS[-1])
    return f"{v} {'at ' if v == 'unresolved' else ''}{THRESHOLDS[-1]:.0%}"


def _certified(outputs: list[_Output]) -> list[str]:
    """Per output with several LAMMPS seeds, each setting's D with its interval and verdict."""
    certified = []
    for o in outputs:
        if o.lammps_seeds < 2:
            continue
        if not o.has_verdicts:
            certified.append(f"- {o.name}: no verdicts in this output (made before granlmp tradeoff compared by "
                             "them): regenerate it")
            continue
        for r in sorted(o.lammps_rows(), key=lambda r: float(r["wall_time_s"])):
            verdict = ", ".join(f"{q} D {fmt_pct(_number(r.get(f'{q}_D')))} ({fmt_pct(_number(r.get(f'{q}_D_lo')))} .. "
                                f"{fmt_pct(_number(r.get(f'{q}_D_hi')))}): {tightest_verdict(r, q)}"
                                for q in QUANTITIES)
            certified.append(f"- {o.name}: {Setting.of_row(r).label} ({float(r['wall_time_s']):.1f} s a run, "
                             f"e_eff - r = {fmt_pct(float(r['restitution_relative_error']))} of 1 - r): {verdict}")
    return certified or ["- no output here has several LAMMPS seeds per setting: no setting is certified at 1%"]


def _noise_scaling(outputs: list[_Output]) -> list[str]:
    """For pairs of outputs of one system at two sampling times: how the density error bar scales."""
    scaling, seen = [], set()
    loaded = [o.js for o in outputs]
    for i, a in enumerate(loaded):
        for c in loaded[i + 1:]:
            pair = tuple(sorted((a["scene"], c["scene"])))
            if (a["n_particles"] == c["n_particles"] and abs(a["density_ratio"] - c["density_ratio"]) < 1e-9
                    and a["sampling_time"] != c["sampling_time"] and pair not in seen):
                seen.add(pair)
                ea, ec = a["reference"]["mean_density_error_bar"], c["reference"]["mean_density_error_bar"]
                p = math.log(ec / ea) / math.log(c["sampling_time"] / a["sampling_time"])
                scaling.append(f"- {a['scene']} and {c['scene']}: the density error bar of one run is "
                               f"{fmt_pct(ea)} at sampling time {a['sampling_time']:g} and {fmt_pct(ec)} at "
                               f"{c['sampling_time']:g}, so it scales as T^{p:.2f} (1/sqrt(T) would be T^-0.5): "
                               + ("a longer run does not reduce it at these times, the seed-to-seed differences "
                                  "are frozen in for longer than the runs; only independent runs average them out."
                                  if p > -0.25 else "consistent with averaging over the correlation time."))
    return ["", "## Does the noise fall as 1/sqrt(sampling time)?", ""] + scaling if scaling else []


def _which_engine(outputs: list[_Output]) -> list[str]:
    choice = [line for line in map(_choice, outputs) if line is not None]
    return ["", "## Which engine", ""] + choice + [
        "", "At the same statistical error the reference engine is the faster one in every scene here, by "
        "the factors above (more in the dilute gas, where LAMMPS spends most of its steps on free flight). "
        "LAMMPS is the choice where the event-driven engine does not go: beyond one machine (MPI), or "
        "physics outside the hard-disk model. The 1%-profile wall times count independent runs, which "
        "holds whatever the correlation time. A single LAMMPS run carries the noise of one run (the floor), "
        "so an error of 1% is resolved only where each setting is the mean of several LAMMPS seeds "
        "(`--lammps-seeds`):", ""] + _certified(outputs)


def _defaults_table(outputs: list[_Output]) -> list[str]:
    """The default and the cheapest 1%-density setting of each output."""
    lines = ["", "## What the scene defaults rest on", "",
             "| scene | setting | (e_eff - r)/(1 - r) | max overlap [d] | "
             + " | ".join(f"{NAMES[q]} sys" for q in QUANTITIES) + " | wall [s] |",
             "|" + " --- |" * (5 + len(QUANTITIES))]
    for o in outputs:
        for label, r in (("default", o.js.get("default")), ("cheapest within 1% in density", o.js.get("cheapest_row"))):
            if r:
                lines.append(f"| {o.name} | {label}: {Setting.of_row(r).label} | "
                             f"{fmt_pct(r['restitution_relative_error'])} | {fmt_cell(r['max_overlap'], '.3g')} | "
                             + " | ".join(fmt_pct(r.get(f"{q}_sys")) for q in QUANTITIES)
                             + f" | {fmt_cell(r['wall_time_s'], '.1f')} |")
    return lines


def _resolved_errors(outputs: list[_Output]) -> list[str]:
    """Every LAMMPS sys above twice what its output resolves (one-number quantities only from seed means)."""
    resolved = []
    for o in outputs:
        res = o.resolvable
        mean_of = f" (mean of {o.js.get('lammps_seeds')} LAMMPS seeds)" if o.lammps_seeds > 1 else ""
        for r in o.lammps_rows():
            label = Setting.of_row(r).label
            for q in QUANTITIES:
                if q in ONE_NUMBER and o.lammps_seeds < 2:
                    continue
                sys_q = float(r[f"{q}_sys"]) if r[f"{q}_sys"] else math.nan
                if math.isfinite(sys_q) and sys_q > 2 * res[q]:
                    resolved.append(f"- {o.name}{mean_of}: {label}: {q} sys {fmt_pct(sys_q)}, twice its "
                                    f"resolvable error {fmt_pct(res[q])} or more")
    return resolved


def _pxx_note(outputs: list[_Output]) -> list[str]:
    multi = [o.name for o in outputs if o.lammps_seeds > 1]
    return ["", "P_xx(x) is one number across the bins (momentum balance makes it the far-wall pressure at "
            "every x), so the offset of a single run is not averaged down over the bins the way a profile's "
            "noise is: its errors above count only from the means of several LAMMPS seeds ("
            + (", ".join(multi) or "none here") + "); a single-seed row's P_xx sys is the offset of one "
            "run, not a resolved error."]


def _rule(resolved: list[str]) -> list[str]:
    """When a LAMMPS default changes, and where the measured defaults stand."""
    default_resolved = any(f"{DEFAULT_SETTING.label}:" in line for line in resolved)
    return ["", "Rule: a default changes only for a setting measured to be more accurate, or as accurate and "
            "cheaper where the measurement resolves the difference, and it must also meet the LAMMPS "
            "engine's single-collision requirement (tests/test_lammps_engine.py: mean restitution error "
            "below 1.5% of (1 - r) and every contact phase within 8% at r = 0.99). The default (hooke, "
            "k = 1e5, 15 steps per contact) "
            + ("shows the resolved errors listed above" if default_resolved
               else "shows no resolved profile error in any output here")
            + " and meets the requirement (+0.36%, -6.3% .. +6.7% at r = 0.99, docs/lammps_engine.md). "
            "Cheaper settings that are within the tolerance in the multi-seed check above (where listed: in "
            "all four quantities) are the user's choice when speed matters; they are not the "
            "default where their single collisions fail the requirement (10 steps: -20% .. +20% of "
            "(1 - r) at r = 0.99; 5 steps: velocity Verlet near its limit), so the defaults stay "
            "hooke, 1e5, 15. For tc see each tradeoff.md: in the dense scene tc = 1e-4 shifts the "
            "temperature and mean free path by ~20%, 1e-5 and below stay at the noise floor; in the "
            "dilute scene no TC collision happens at any tc."]


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "readme":
        sys.stdout.write(readme(sys.argv[2:]))
    else:
        print("usage: python -m granlmp.workflows.tradeoff_report readme DIR ...  "
              "(the command is `granlmp tradeoff`)", file=sys.stderr)
        sys.exit(2)


def write_csv(path: Path, rows: list[dict]) -> None:
    """tradeoff.csv: one line per row, every column any row has (empty where NaN); written whole, then
    renamed into place (granlmp.rundir.write_text)."""
    keys = list(rows[0])
    for r in rows[1:]:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        w.writerow([(repr(v) if math.isfinite(v) else "") if isinstance(v, float) else str(v)
                    for v in (r.get(k, "") for k in keys)])
    write_text(path, buf.getvalue())
