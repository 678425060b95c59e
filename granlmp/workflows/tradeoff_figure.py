"""The page of ``granlmp tradeoff --tolerance/--budget``: the answer line, ``answer.json``, the
Pareto figure (cost against |D| per quantity, the tolerance band, the front and the chosen
setting) and the table of every candidate's verdicts; and the fixed grid's figure.

Every number in the text is computed here from the search (:mod:`granlmp.analysis.stats.sequential`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granlmp.analysis.plots import save_figure, styled
from granlmp.analysis.stats.pareto import pareto_front
from granlmp.rundir import write_json, write_text
from granlmp.scene import VALIDATE_TOLERANCES, Scene
from granlmp.workflows.tradeoff_grid import DEFAULT_SETTING, QUANTITIES, Setting
from granlmp.workflows.validate import DESCRIPTIONS

SHORT_NAMES = {"density_ratio": "density", "density_tilt": "density tilt", "pressure_far_wall": "far-wall pressure",
               "pressure_xx": "P_xx", "temperature": "temperature", "mean_free_path": "mean free path"}


def _name(q: str) -> str:
    return SHORT_NAMES.get(q, DESCRIPTIONS.get(q, q))


def _pct(v: float, sign: bool = True) -> str:
    return f"{100 * v:+.2f}%" if sign else f"{100 * v:.3g}%"


def _minutes(s: float) -> str:
    return f"{s:.2g} s" if s < 10 else f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min" if s < 5400 else f"{s / 3600:.1f} h"


@dataclass
class Answer:
    """What one answer found (made by :func:`granlmp.workflows.tradeoff.answer`)."""

    scene: Scene
    search: object  # granlmp.analysis.stats.sequential.Search
    decision: object  # its Decision
    settings: dict  # key -> Setting
    refused: dict  # key -> LAMMPS's message
    tolerances: dict
    reference_runs: int
    reference_cost: float
    scaling: dict
    budget_s: float
    wall_s: float
    budget_stopped: bool
    jobs: int
    default_cost: tuple  # (s, measured?)
    sampling_time: float
    equilibration_time: float
    command: str
    short_runs: int = 0  # reference runs at a quarter of the sampling time
    run_length: dict | None = None  # sequential.choose_run_length's choice: every LAMMPS run's sampling-time factor
    reused: int = 0  # runs complete before this call

    # ------------------------------------------------------------------ the line
    def _c(self, key):
        return self.search.candidates[key]

    def lammps_runs(self) -> int:
        return sum(len(c.runs) for c in self.search.candidates.values())

    def _confidence(self) -> str:
        return f"{100 * self.search.confidence:.4g}%"

    def _quantities(self, key: str) -> str:
        parts = []
        for q, e in self._c(key).estimates.items():
            span = f"{_pct(e.difference)}, {self._confidence()} interval {_pct(e.low)} .. {_pct(e.high)}"
            word = {"within": "within", "outside": "outside", "unresolved": "unresolved at"}[e.verdict]
            parts.append(f"{_name(q)} {word} {_pct(e.tolerance, False)} ({span})")
        return ", ".join(parts)

    def _default_words(self, key: str) -> str:
        if key == DEFAULT_SETTING.key:
            return "the default"
        cost, measured = self.default_cost
        ratio = cost / self._c(key).cost
        how = "" if measured else ", its cost estimated from its time step"
        return (f"{ratio:.1f}x cheaper than the default{how}" if ratio >= 1
                else f"{1 / ratio:.1f}x dearer than the default{how}")

    def _tail(self) -> str:
        reused = f" ({self.reused} of the runs reused from an earlier call)" if self.reused else ""
        return (f"{self.lammps_runs()} LAMMPS runs and {self.reference_runs + self.short_runs} reference runs, "
                f"{_minutes(self.wall_s)}{reused}")

    def line(self) -> str:
        d = self.decision
        if d.answer == "certified":
            st = self.settings[d.chosen]
            return (f"cheapest within tolerances: {st.words}, {self._c(d.chosen).cost:.3g} s a run "
                    f"({self._default_words(d.chosen)}); {self._quantities(d.chosen)}; {self._tail()}")
        if d.answer == "none":
            head = "no candidate meets the tolerances"
            if d.closest:
                head += (f"; the closest is {self.settings[d.closest].words}, {self._c(d.closest).cost:.3g} s a run: "
                         f"{self._quantities(d.closest)}")
            return f"{head}; {self._tail()}"
        names = [self.settings[k].words for k in d.open]
        secs = self.search.seconds_to_decide(d, self.jobs)
        what = " and ".join(names[:2]) if len(names) > 1 else names[0] if names else "the candidates"
        verb = "between " if len(names) > 1 else ""
        why = "within the budget" if self.budget_stopped else f"after {self.search.candidates[d.open[0]].max_looks} looks"
        wait = f", {len(d.waiting)} dearer candidates waiting behind them" if d.waiting else ""
        if math.isfinite(secs):
            head = f"unresolved {why}: about {_minutes(secs)} more would decide {verb}{what}{wait}"
        else:
            head = f"unresolved {why}: no finite effort decides {verb}{what} (a difference sits on its tolerance){wait}"
        now = "; ".join(f"{self.settings[k].words}: {self._quantities(k)}" for k in d.open if self._c(k).estimates)
        return f"{head}; {now + '; ' if now else ''}{self._tail()}"

    def _seconds_to_decide(self) -> float | None:
        """Wall time [s] the frontier needs to be decided; None when certified, none, or no finite effort."""
        if self.decision.answer != "unresolved":
            return None
        s = self.search.seconds_to_decide(self.decision, self.jobs)
        return s if math.isfinite(s) else None

    # ------------------------------------------------------------------ json
    def to_json(self) -> dict:
        d = self.decision
        key = d.chosen if d.answer == "certified" else None
        shown = key or d.closest
        return {
            "answer": d.answer, "setting": self.settings[key].spec if key else None,
            "cost_per_run_s": self._c(key).cost if key else None,
            "quantities": {q: e.to_dict() for q, e in self._c(shown).estimates.items()} if shown else {},
            "closest": self.settings[d.closest].spec if d.closest else None,
            "runs": {"lammps": self.lammps_runs(), "reference": self.reference_runs + self.short_runs,
                     "reference_full_length": self.reference_runs},
            "wall_s": self.wall_s, "reused_runs": self.reused, "budget_s": self.budget_s, "budget_stopped": self.budget_stopped,
            "line": self.line(), "command": self.command, "tolerances": self.tolerances,
            "confidence_per_look": self.search.confidence,
            "pairing": {q: {"used": bool(self.search.pairing.get(q, False)),
                            "paired_over_unpaired_error": self.search.pairing_measured.get(q)}
                        for q in self.tolerances},
            "noise_scaling": self.scaling, "run_length": self._run_length_json(),
            "more_runs_to_decide": {self.settings[k].spec: v for k, v in d.more_runs.items()},
            "seconds_to_decide": self._seconds_to_decide(),
            "candidates": {self.settings[k].spec: {
                "status": c.status, "cost_per_run_s": c.cost, "runs": len(c.runs), "looks": c.looks,
                "quantities": {q: e.to_dict() for q, e in c.estimates.items()}, "failed": c.failed or None}
                for k, c in self.search.candidates.items()},
            "refused": {self.settings[k].spec: m for k, m in self.refused.items()}}

    # ------------------------------------------------------------------ markdown
    def markdown(self) -> str:
        sc = self.scene
        lines = [self.line(), "", f"# The trade: {sc.name}", "",
                 f"Made by `{self.command}` (module `granlmp.workflows.tradeoff`; do not edit by hand).", "",
                 f"Scene: {sc.description or sc.name}. N = {sc.system.n_particles}, rho/rho_c = {sc.density_ratio:.3f}; "
                 f"each run equilibrates {self.equilibration_time:g} and samples {self.sampling_time:g}.", "",
                 "Tolerances: " + ", ".join(f"{_name(q)} ({q}) {_pct(t, False)}" for q, t in self.tolerances.items())
                 + ". D = (LAMMPS - exact)/exact per quantity as `granlmp validate` defines it; each look's "
                 f"interval is at {self._confidence()}: the 90% of validate spent over "
                 f"{next(iter(self.search.candidates.values())).max_looks} looks per candidate (Bonferroni), so "
                 "that under the optional stopping of this search a quantity whose true D sits on its tolerance "
                 "is called within at most 5% of the time (granlmp.analysis.stats.sequential).", "",
                 f"Reference: {self.reference_runs} seeds, {self.reference_cost:.3g} s a run (median), and "
                 f"{self.short_runs} at a quarter of the sampling time. "
                 f"Budget {_minutes(self.budget_s)}, spent {_minutes(self.wall_s)} on {self.jobs} parallel runs"
                 + (" (stopped by the budget)." if self.budget_stopped else "."), ""]
        lines += self._pairing_lines() + self._scaling_lines()
        lines += ["![Pareto](tradeoff.png)", "", "`tradeoff.png`: cost per run against |D| per quantity "
                  "(bars: the interval), the tolerance band shaded, the Pareto front dashed, the chosen "
                  "setting ringed; each candidate numbered, the legend giving its setting and cost.", ""] + self._table()
        return "\n".join(lines) + "\n"

    def _pairing_lines(self) -> list[str]:
        out = []
        for q in self.tolerances:
            g = self.search.pairing_measured.get(q)
            if g is None:
                out.append(f"- pairing, {_name(q)}: not measured (fewer than 6 LAMMPS runs with their reference seed)")
            else:
                used = "used" if self.search.pairing.get(q) else "not used"
                out.append(f"- pairing, {_name(q)}: paired over unpaired error {g:.2f} on these runs (both "
                           f"engines start from the same state for a seed): {used}")
        return out + [""]

    def _scaling_lines(self) -> list[str]:
        t_eq, t_s = self.equilibration_time, self.sampling_time
        out = []
        for q, s in self.scaling.items():
            head = (f"- noise against sampling time, {_name(q)}: error ~ T^-{s['beta']:.2f} +- {s['error']:.2f} "
                    f"({s['seeds'][0]} reference seeds at T = {t_s:g}, {s['seeds'][1]} at a quarter of it)")
            if s["kind"] == "frozen":
                out.append(head + ": frozen noise, longer runs do not reduce it; only new seeds do (a "
                           "crystalline or glassy scene freezes its seed differences)")
            elif s["kind"] == "1/sqrt(T)":
                gain = 1 - ((t_eq + 4 * t_s) / (4 * t_s)) / ((t_eq + t_s) / t_s)
                out.append(head + f": falls as 1/sqrt(T); at equal error, runs 4x longer cost {100 * gain:.0f}% less "
                           "than new seeds (equilibration paid once), before the t quantile's fewer dof")
            else:
                out.append(head + ": between frozen and 1/sqrt(T)")
        return out + ([""] if out else []) + self._run_length_lines()

    def _run_length_json(self) -> dict | None:
        rl = self.run_length
        if rl is None:
            return None
        return {"factor": rl["factor"], "lammps_sampling_time": rl["factor"] * self.sampling_time,
                "expected": {f"{f:g}": {"runs": v["runs"], "cost_per_run_s": v["cost_per_run_s"],
                                        "seconds": v["seconds"] if math.isfinite(v["seconds"]) else None}
                             for f, v in rl["factors"].items()}}

    def _run_length_lines(self) -> list[str]:
        rl = self.run_length
        if rl is None:
            return []
        f, t_s = rl["factor"], self.sampling_time
        parts = [(f"{g:g}x: {v['runs']} runs of {v['cost_per_run_s']:.3g} s, {_minutes(v['seconds'])}"
                  if v["runs"] is not None else f"{g:g}x: no look of the schedule resolves it")
                 for g, v in rl["factors"].items()]
        reached = any(v["runs"] is not None for v in rl["factors"].values())
        why = ("the least expected wall time" if reached else
               "no run length resolves it within the schedule of looks, so seeds, which also average frozen noise")
        what = (f"every LAMMPS run samples {f * t_s:g}, {f:g}x the scene's {t_s:g}" if f != 1
                else f"every LAMMPS run samples the scene's {t_s:g}, and the search adds seeds")
        return [f"Run length against seeds (granlmp.analysis.stats.sequential.choose_run_length): {what}: {why}. "
                "Expected effort until an exactly agreeing setting is within on every quantity, from the reference "
                "seeds' scatter, each exponent less its error, the schedule of looks and each look's t quantile: "
                + "; ".join(parts) + ".", ""]

    def _table(self) -> list[str]:
        qs = list(self.tolerances)
        head = ["setting", "cost per run [s]", "LAMMPS runs", "looks", "status"] + [
            f"{_name(q)} D (interval), tol {_pct(self.tolerances[q], False)}" for q in qs]
        lines = ["## Every candidate", "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for c in self.search.by_cost():
            cells = [self.settings[c.name].spec, f"{c.cost:.3g}" + ("" if c.runs else " (est.)"), str(len(c.runs)),
                     str(c.looks), c.status + (f": {c.failed}" if c.failed else "")]
            for q in qs:
                e = c.estimates.get(q)
                cells.append(f"{_pct(e.difference)} ({_pct(e.low)} .. {_pct(e.high)}) {e.verdict}" if e else "-")
            lines.append("| " + " | ".join(cells) + " |")
        for k, m in self.refused.items():
            lines.append(f"| {self.settings[k].spec} | - | 0 | 0 | refused: {m} |" + " - |" * len(qs))
        return lines + [""]

    def write(self, out: Path) -> str:
        """answer.json, tradeoff.md and tradeoff.png in ``out``; returns the answer line."""
        out = Path(out)
        write_json(out / "answer.json", self.to_json())
        save_figure(pareto_figure(self), out / "tradeoff.png")
        write_text(out / "tradeoff.md", self.markdown())
        return self.line()


def _abs_span(low: float, mid: float, high: float) -> tuple[float, float, float]:
    """|D| and the range of |D| over the interval [low, high] of D."""
    lo = 0.0 if low <= 0 <= high else min(abs(low), abs(high))
    return abs(mid), lo, max(abs(low), abs(high))


@dataclass
class Point:
    """One setting on the figure: its legend text, cost per run [s] and, per quantity, |D| with
    the range of |D| over its interval (:func:`_abs_span`)."""

    label: str
    cost: float
    spans: dict  # quantity -> (|D|, low, high), fractions


#: inches of one panel, and panels per row
PANEL, COLUMNS = (5.0, 3.4), 2
#: least distance [points] in x or in y between the centres of two numbers in a panel (their
#: circles are about 9 points across)
NUMBER_GAP = 10.5
#: offsets [points] tried, in order, for a number that would overlap one already placed
OFFSETS = [(0.0, 0.0)] + [(r * math.cos(a), r * math.sin(a)) for r in (10.0, 17.0, 24.0, 31.0)
                          for a in np.radians([90, 0, 180, 270, 45, 135, 225, 315])]


def _place_numbers(ax, points: list, q: str, first: int | None = None) -> list:
    """Each point's number (its index + 1) at the point, or the nearest offset of :data:`OFFSETS`
    that keeps it :data:`NUMBER_GAP` from the numbers placed before (point ``first``, the chosen
    one, then in the order of ``points``), with a leader line to its
    point when moved; returns the Annotations.  Call it once the figure is laid out (drawn)."""
    to_pt = 72.0 / ax.figure.dpi
    placed, texts = [], []
    order = sorted(range(len(points)), key=lambda i: i != first)
    for i in order:
        p = points[i]
        if q not in p.spans:
            continue
        x, y = ax.transData.transform((p.cost, 100 * p.spans[q][0])) * to_pt
        off = next((o for o in OFFSETS if all(max(abs(x + o[0] - a), abs(y + o[1] - b)) >= NUMBER_GAP
                                             for a, b in placed)), OFFSETS[-1])
        placed.append((x + off[0], y + off[1]))
        moved = off != (0.0, 0.0)
        texts.append(ax.annotate(
            str(i + 1), (p.cost, 100 * p.spans[q][0]), xytext=off, textcoords="offset points", ha="center",
            va="center", fontsize=7, fontweight="bold", zorder=6,
            bbox=dict(boxstyle="circle,pad=0.15", fc="white", ec="0.3", lw=0.5),
            arrowprops=dict(arrowstyle="-", color="0.2", lw=0.7, shrinkA=0, shrinkB=2) if moved else None))
    return texts


@styled
def panels_figure(points: list, tolerances: dict, chosen: int | None = None, chosen_words: str = "chosen",
                  reference_cost: float | None = None, tolerance_words: str = "tolerance"):
    """One panel per quantity, :data:`COLUMNS` to a row: cost per run against |D| [%] of each
    point with the range of its interval as error bars, the tolerance band shaded, the Pareto
    front (no cheaper setting has a smaller |D|) dashed and point ``chosen`` (an index of
    ``points``) ringed.  The points carry numbers, placed apart (:func:`_place_numbers`), and a
    legend table beside the panels gives each number's setting and cost; returns the Figure."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    qs = list(tolerances)
    cols = min(COLUMNS, len(qs))
    rows = math.ceil(len(qs) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(PANEL[0] * cols + 2.6, PANEL[1] * rows), squeeze=False)
    costs = [p.cost for p in points]
    for ax in axes.flat[len(qs):]:
        ax.set_visible(False)
    for ax, q in zip(axes.flat, qs):
        tol = 100 * tolerances[q]
        ax.axhspan(0, tol, color="#009E73", alpha=0.12, lw=0)
        ax.axhline(tol, color="#009E73", lw=0.9)
        here = [(i, p) for i, p in enumerate(points) if q in p.spans]
        top = 0.0
        for i, p in here:
            m, lo, hi = (100 * v for v in p.spans[q])
            hi = min(hi, 10 * max(tol, m))  # an unbounded interval is drawn to the panel's edge
            top = max(top, hi)
            ax.errorbar([p.cost], [m], yerr=[[m - lo], [hi - m]], fmt="none", ecolor="0.35", elinewidth=1.0,
                        capsize=3, zorder=3)
            if i == chosen:
                ax.plot([p.cost], [m], "o", ms=17, mfc="none", mec="#D55E00", mew=1.8, zorder=5)
        if here:
            c = np.array([p.cost for _, p in here])
            d = np.array([p.spans[q][0] for _, p in here])
            f = pareto_front(c, d)
            ax.plot(c[f], 100 * d[f], ls="--", color="k", lw=0.9, zorder=2)
        if reference_cost is not None and math.isfinite(reference_cost):
            ax.axvline(reference_cost, color="0.5", ls=":", lw=1.0)
        if costs and max(costs) > 3 * min(costs):
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
        else:
            ax.ticklabel_format(axis="x", style="plain", useOffset=False)
        ax.margins(x=0.12)
        ax.set_ylim(0, 1.15 * max(top, 1.3 * tol))
        ax.set_xlabel("wall time per LAMMPS run [s]")
        ax.set_ylabel(f"|D| of {_name(q)} [%]")
        ax.set_title(f"{_name(q)} ({tolerance_words} {tol:.3g}%)")
    handles, labels = _legend_table(points, chosen, chosen_words, tolerance_words, reference_cost)
    fig.legend(handles, labels, loc="outside right upper", title="setting, cost per run", alignment="left")
    fig.draw_without_rendering()  # the layout, so that data -> points is the saved one
    for ax, q in zip(axes.flat, qs):
        _place_numbers(ax, points, q, chosen)
    return fig


def _legend_table(points, chosen, chosen_words, tolerance_words, reference_cost):
    """The handles and texts of the legend: each number's setting and cost, then the marks."""
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], ls="none", marker=f"${i}$", ms=6 + 3 * len(str(i)), color="k")
               for i in range(1, len(points) + 1)]
    labels = [f"{p.label}, {p.cost:.3g} s" + (f" ({chosen_words})" if i == chosen else "")
              for i, p in enumerate(points)]
    handles += [Line2D([], [], color="#009E73", lw=6, alpha=0.3), Line2D([], [], color="k", ls="--", lw=0.9),
                Line2D([], [], ls="none", marker="o", ms=10, mfc="none", mec="#D55E00", mew=1.8),
                Line2D([], [], color="0.35", marker="|", ms=8, ls="none")]
    labels += [f"within {tolerance_words}", "Pareto front", chosen_words, "interval of |D|"]
    if reference_cost is not None and math.isfinite(reference_cost):
        handles.append(Line2D([], [], color="0.5", ls=":"))
        labels.append("exact engine's wall time")
    return handles, labels


def pareto_figure(a: Answer):
    """The answer's figure (:func:`panels_figure`): every candidate looked at, cheapest first,
    the tolerances of the search, the chosen setting ringed."""
    looked = [c for c in a.search.by_cost() if c.estimates]
    chosen = a.decision.chosen if a.decision.answer == "certified" else None
    points = [Point(a.settings[c.name].spec, c.cost,
                    {q: _abs_span(e.low, e.difference, e.high) for q, e in c.estimates.items()}) for c in looked]
    index = next((i for i, c in enumerate(looked) if c.name == chosen), None)
    return panels_figure(points, a.tolerances, index, "chosen")


#: the fixed grid's band: validate's tolerance of each quantity's D (the density's D is its tilt)
GRID_TOLERANCES = {q: VALIDATE_TOLERANCES["density_tilt" if q == "density_ratio" else q] for q in QUANTITIES}


def grid_points(rows: list[dict]) -> tuple[list, int | None]:
    """The completed LAMMPS rows of the fixed grid as :class:`Point` (cheapest first), and the
    index of the default setting among them (None when it was not run)."""
    runs = sorted((r for r in rows if r["engine"] == "lammps" and r["status"] == "complete"),
                  key=lambda r: r["wall_time_s"])
    points = []
    for r in runs:
        spans = {q: _abs_span(r[f"{q}_D_lo"], r[f"{q}_D"], r[f"{q}_D_hi"]) for q in QUANTITIES
                 if all(math.isfinite(r[f"{q}_{m}"]) for m in ("D", "D_lo", "D_hi"))}
        points.append(Point(Setting.of_row(r).spec, r["wall_time_s"], spans))
    default = next((i for i, r in enumerate(runs) if Setting.of_row(r) == DEFAULT_SETTING), None)
    return points, default


def grid_pareto(rows: list[dict]):
    """The fixed grid's figure (:func:`panels_figure`): |D| of each quantity against wall time,
    one point per completed LAMMPS setting, validate's tolerances as the band, the default
    setting ringed and the exact engine's wall time dotted; returns the Figure."""
    points, default = grid_points(rows)
    ref = [r for r in rows if r["key"] == "reference"]
    return panels_figure(points, GRID_TOLERANCES, default, "the default",
                         reference_cost=ref[0]["wall_time_s"] if ref else None,
                         tolerance_words="validate's tolerance")


def grid_figure(path: Path, rows: list[dict], floor: dict | None = None) -> None:
    """:func:`grid_pareto` written to ``path``.  ``floor`` is accepted for the callers' sake and
    not drawn (a mean |relative difference|, not a D)."""
    save_figure(grid_pareto(rows), path)
