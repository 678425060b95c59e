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

from granlmp.analysis.plots import save_figure, tradeoff_figure
from granlmp.analysis.stats.ensemble import pareto_front
from granlmp.rundir import write_json, write_text
from granlmp.scene import Scene
from granlmp.workflows.tradeoff_grid import DEFAULT_SETTING, QUANTITIES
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
            "noise_scaling": self.scaling,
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
                  "setting starred.", ""] + self._table()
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
                out.append(head + ": frozen noise, longer runs do not reduce it; only new seeds do, and this "
                           "search adds seeds (a crystalline or glassy scene freezes its seed differences)")
            elif s["kind"] == "1/sqrt(T)":
                gain = 1 - ((t_eq + 4 * t_s) / (4 * t_s)) / ((t_eq + t_s) / t_s)
                out.append(head + f": falls as 1/sqrt(T); runs 4x longer would cost {100 * gain:.0f}% less than "
                           "new seeds for the same error (equilibration paid once); this search adds seeds, "
                           "whose scatter is its error")
            else:
                out.append(head + ": between frozen and 1/sqrt(T); new seeds are the safe effort, and this search adds seeds")
        return out + ([""] if out else [])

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


def _abs_span(e) -> tuple[float, float, float]:
    """|D| and the range of |D| over the interval."""
    lo = 0.0 if e.low <= 0 <= e.high else min(abs(e.low), abs(e.high))
    return abs(e.difference), lo, max(abs(e.low), abs(e.high))


def pareto_figure(a: Answer):
    """One panel per quantity: cost per run against |D| [%] with the interval's range, the
    tolerance band, the Pareto front of the candidates looked at, the chosen one starred;
    one legend for all panels, beside them (no label on a point)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator, NullFormatter
    qs = list(a.tolerances)
    looked = [c for c in a.search.by_cost() if c.estimates]
    fig, axes = plt.subplots(1, len(qs), figsize=(4.2 * len(qs) + 2.4, 3.8), squeeze=False)
    colours = plt.get_cmap("tab20")(np.linspace(0, 1, max(len(looked), 1)))
    chosen = a.decision.chosen if a.decision.answer == "certified" else None
    for ax, q in zip(axes[0], qs):
        ax.axhspan(0, 100 * a.tolerances[q], color="0.9", label="_tol")
        ax.axhline(100 * a.tolerances[q], color="0.5", lw=0.8)
        cost, mid = [], []
        for c, col in zip(looked, colours):
            e = c.estimates[q]
            m, lo, hi = _abs_span(e)
            hi = min(hi, 10 * max(a.tolerances[q], m))  # an unbounded interval is drawn to the panel's edge
            ax.errorbar([c.cost], [100 * m], yerr=[[100 * (m - lo)], [100 * (hi - m)]], fmt="s" if c.name == chosen
                        else "o", ms=11 if c.name == chosen else 6, color=col, capsize=3,
                        label=a.settings[c.name].spec)
            cost.append(c.cost)
            mid.append(m)
        if looked:
            f = pareto_front(np.array(cost), np.array(mid))
            ax.plot(np.array(cost)[f], 100 * np.array(mid)[f], "k--", lw=0.8)
        if chosen is not None:
            c = a.search.candidates[chosen]
            ax.plot([c.cost], [100 * abs(c.estimates[q].difference)], "*", color="k", ms=14, zorder=5)
        if cost and max(cost) > 3 * min(cost):
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
        else:  # a narrow range: plain numbers, no offset, so that no tick labels overlap
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.ticklabel_format(axis="x", style="plain", useOffset=False)
        ax.margins(x=0.15)
        ax.set_xlabel("wall time per LAMMPS run [s]")
        ax.set_ylabel(f"|D| of {_name(q)} [%]")
        ax.set_title(f"{_name(q)}: tolerance {_pct(a.tolerances[q], False)}")
        ax.set_ylim(bottom=0)
    if looked:
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="center right", fontsize=8, title="setting (star: chosen)")
        fig.subplots_adjust(right=1 - 2.2 / fig.get_size_inches()[0], wspace=0.35, bottom=0.15)
    return fig


def grid_figure(path: Path, rows: list[dict], floor: dict) -> None:
    """The fixed grid's tradeoff.png: each quantity's rel against wall time, one point per
    completed LAMMPS run."""
    runs = [r for r in rows if r["engine"] == "lammps" and r["status"] == "complete"]
    ref = [r for r in rows if r["key"] == "reference"]
    fig = tradeoff_figure(
        [r["wall_time_s"] for r in runs], {q: [r[f"{q}_rel"] for r in runs] for q in QUANTITIES},
        [r["normal_model"] for r in runs],
        [f"{r['stiffness']:.0e}/{r['steps_per_contact']:g}".replace("+0", "") for r in runs],
        floors=floor, reference_wall_time=ref[0]["wall_time_s"] if ref else None,
        markers={"hooke": "o", "hertz": "s"})
    save_figure(fig, path)

