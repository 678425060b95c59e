"""Two checks on the answer of ``granlmp tradeoff --tolerance/--budget``: is the scene a crystal
(bond order psi_6 of one exact-engine run, :mod:`granlmp.analysis.measure.order`), and does a
certified setting hold on fresh seeds (its re-validation)?  :class:`CheckedAnswer` is the
answer page (:class:`granlmp.workflows.tradeoff_figure.Answer`) with both: a warning line under
the answer, ``crystal`` and ``revalidation`` in answer.json, and no "certified" unless the
re-validation agrees.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from granlmp.analysis.measure import order
from granlmp.analysis.measure.bins import fully_reachable
from granlmp.analysis.measure.frames import frames_from_lammps_dump
from granlmp.analysis.stats import sequential
from granlmp.analysis.stats.agreement import CONFIDENCE
from granlmp.rundir import RunDir
from granlmp.scene import Scene
from granlmp.workflows.runner import RunTask
from granlmp.workflows.tradeoff_figure import Answer, _name, _pct

#: mean local |psi_6| above which a bin is crystal: the reproduction's criterion (its Fig. 2
#: boxes are "mostly crystal" where the mean local |psi_6| beyond the freezing front exceeds 0.8,
#: granlmp.workflows.paper_fig2_fig3), between the hard-disk fluid's ~0.4-0.5 at area fraction
#: 0.5 and the crystal's ~0.9 and above (docs/reference_engine.md, "Bond-orientational order psi_6")
CRYSTAL_PSI6 = 0.8
#: trajectory frames of the order run over its sampling window (at most one per sample)
ORDER_FRAMES = 20
#: fresh seeds of a re-validation: run.seed + this + j, never a seed of the search (run.seed + j,
#: j below sequential's FIRST_SEEDS + STEP_SEEDS * MAX_LOOKS and tradeoff's REF_MAX)
REVALIDATION_SEED_OFFSET = 5000
#: looks of a re-validation at most: the first on as many fresh seeds as the search used, each further one
#: (while a quantity is unresolved and the budget has room) on as many again
REVALIDATION_LOOKS = 3


# ----------------------------------------------------------------------------- crystal
def crystal_verdict(x, local, reachable, threshold: float = CRYSTAL_PSI6, frames: int = 0) -> dict:
    """Crystal or not from a profile of mean local |psi_6| (``local``, per bin at ``x``): the
    fully reachable bins above ``threshold``; ``warning`` is the sentence of the answer (None if none)."""
    x, local = np.asarray(x, float), np.asarray(local, float)
    ok = fully_reachable(np.asarray(reachable, float)) & np.isfinite(local)
    hot = ok & (local > threshold)
    out = {"measured": bool(ok.any()), "threshold": threshold, "frames": int(frames), "bins": int(ok.sum()),
           "crystal_bins": int(hot.sum()), "crystal": bool(hot.any()),
           "max_local_psi6": float(local[ok].max()) if ok.any() else math.nan,
           "x_of_max": float(x[ok][np.argmax(local[ok])]) if ok.any() else math.nan,
           "crystal_x": [float(x[hot].min()), float(x[hot].max())] if hot.any() else None, "warning": None}
    if hot.any():
        lo, hi = out["crystal_x"]
        out["warning"] = (f"warning: this scene is crystalline in {out['crystal_bins']} of {out['bins']} bins (x = "
                          f"{lo:.3g} .. {hi:.3g}): mean local |psi_6| up to {out['max_local_psi6']:.2f}, above "
                          f"{threshold:g} (the reproduction's crystal threshold), from one exact-engine run with "
                          f"{frames} frames; a crystal freezes its seed differences (only new seeds reduce the "
                          "noise), and the answer holds for this crystal, not for a fluid")
    return out


def order_scene(scene: Scene) -> Scene:
    """The scene with trajectory frames: :data:`ORDER_FRAMES` over its sampling, at least one sample apart."""
    ti = max(scene.run.sample_interval, scene.run.sampling_time / ORDER_FRAMES)
    return scene.with_overrides({"measure.trajectory_interval": ti}, source="tradeoff")


def order_task(scene: Scene, runs_dir) -> RunTask:
    return RunTask("reference_order", order_scene(scene), "reference", runs_dir / "reference_order")


def measure_crystal(task: RunTask, summaries: dict) -> dict:
    """:func:`crystal_verdict` of the order run ``task`` (complete in ``summaries``): psi_6 of its
    frames after equilibration, in the scene's bins."""
    if task.key not in summaries:
        return {"measured": False, "crystal": False, "warning": None, "why": "the order run failed"}
    rd = RunDir(task.out)
    sc, prof = task.scene, rd.read_profiles()
    unit = summaries[task.key].get("trajectory_time_unit") or 1e-3
    frames = [f.positions for f in frames_from_lammps_dump(rd.trajectory_file, sc.system.length, sc.system.width, unit)
              if f.time >= sc.run.equilibration_time - 1e-9]
    if not frames:
        return {"measured": False, "crystal": False, "warning": None, "why": "no frame after equilibration"}
    op = order.psi6_profile(frames, np.linspace(0.0, sc.system.length, sc.measure.bins + 1))
    return crystal_verdict(op.x, op.local, prof["reachable_fraction"], frames=op.frames)


# ----------------------------------------------------------------------------- re-validation
def fresh_seeds(seed0: int, n: int) -> list[int]:
    return [seed0 + REVALIDATION_SEED_OFFSET + j for j in range(n)]


def revalidation(search, name: str, fresh: dict, confidence: float = CONFIDENCE) -> dict:
    """Candidate ``name`` of ``search`` on fresh LAMMPS runs (``fresh``: seed -> {quantity: value})
    against the search's reference runs: one planned look at ``confidence`` (unpaired: a fresh
    seed has no reference run).  ``agree``: every quantity within on the fresh seeds too."""
    c = search.candidates[name]
    quantities = {}
    for q, tol in search.tolerances.items():
        e = sequential.estimate(search.reference[q], {s: v.get(q, math.nan) for s, v in fresh.items()}, tol,
                                confidence)
        quantities[q] = {"fresh": e.to_dict(), "search": c.estimates[q].to_dict() if q in c.estimates else None}
    agree = bool(fresh) and all(v["fresh"]["verdict"] == "within" for v in quantities.values())
    return {"setting": name, "run": True, "seeds": sorted(fresh), "runs": len(fresh), "confidence": confidence,
            "search_confidence": search.confidence, "quantities": quantities, "agree": agree}


def not_run(name: str, why: str, seconds: float) -> dict:
    """The re-validation that the budget left no room for (the answer is then not certified)."""
    return {"setting": name, "run": False, "why": why, "seconds_needed": seconds, "agree": False}


@dataclass
class CheckedAnswer(Answer):
    """The answer with the crystal check and the re-validation of a certified setting."""

    crystal: dict | None = None
    revalidation: dict | None = None

    def certified(self) -> bool:
        """Certified by the search and confirmed by its re-validation."""
        return self.decision.answer == "certified" and bool(self.revalidation and self.revalidation["agree"])

    def line(self) -> str:
        base = super().line()
        r = self.revalidation
        if self.decision.answer != "certified" or r is None:
            return base
        words = self.settings[r["setting"]].words
        if not r["run"]:
            return (f"not certified: {words} is within on the search's seeds, but its re-validation on fresh "
                    f"seeds ({r['seconds_needed']:.0f} s) did not fit in the budget; search: {base}")
        if r["agree"]:
            return f"{base}; re-validated on {r['runs']} fresh seeds: {self._fresh_words()}"
        return (f"not certified: {words} was within on the search's seeds, but not on {r['runs']} fresh seeds "
                f"({self._fresh_words()}); search: {base}")

    def _tail(self) -> str:
        extra = []
        if self.revalidation and self.revalidation["run"]:
            extra.append(f"{self.revalidation['runs']} fresh LAMMPS runs of the re-validation")
        if self.crystal and self.crystal.get("measured"):
            extra.append("1 exact-engine run for the bond order")
        return super()._tail() + (f" (and {' and '.join(extra)})" if extra else "")

    def _fresh_words(self) -> str:
        r = self.revalidation
        return ", ".join(f"{_name(q)} {v['fresh']['verdict']} ({_pct(v['fresh']['difference'])}, "
                         f"{100 * r['confidence']:.4g}% interval {_pct(v['fresh']['low'])} .. {_pct(v['fresh']['high'])})"
                         for q, v in r["quantities"].items())

    def to_json(self) -> dict:
        out = super().to_json() | {"crystal": self.crystal, "revalidation": self.revalidation}
        out["runs"] = dict(out["runs"], revalidation_lammps=self.revalidation["runs"] if self.revalidation and
                           self.revalidation["run"] else 0, order_reference=int(bool(self.crystal and self.crystal.get("measured"))))
        if self.decision.answer == "certified" and not self.certified():
            out.update(answer="unresolved", setting=None, cost_per_run_s=None,
                       certified_before_revalidation=self.settings[self.decision.chosen].spec)
        return out

    def markdown(self) -> str:
        lines = super().markdown().split("\n")
        extra = ([self.crystal["warning"], ""] if self.crystal and self.crystal.get("warning") else [])
        head = lines[:2] + extra + lines[2:]
        i = next((k for k, t in enumerate(head) if t.startswith("![Pareto]")), len(head))
        return "\n".join(head[:i] + self._crystal_lines() + self._revalidation_lines() + head[i:])

    def _crystal_lines(self) -> list[str]:
        c = self.crystal
        if not c:
            return []
        if not c["measured"]:
            return [f"Bond order: not measured ({c.get('why', 'no reachable bin')}).", ""]
        return [f"Bond order (one exact-engine run, {c['frames']} frames): mean local |psi_6| at most "
                f"{c['max_local_psi6']:.2f} (x = {c['x_of_max']:.3g}); {c['crystal_bins']} of {c['bins']} bins above "
                f"{c['threshold']:g}, the reproduction's crystal threshold: "
                + ("crystalline." if c["crystal"] else "a fluid."), ""]

    def _revalidation_lines(self) -> list[str]:
        r = self.revalidation
        if not r:
            return []
        spec = self.settings[r["setting"]].spec
        if not r["run"]:
            return [f"Re-validation of {spec}: not run ({r['why']}; it needs about {r['seconds_needed']:.0f} s).", ""]
        outside = any(v["fresh"]["verdict"] == "outside" for v in r["quantities"].values())
        looks = (f"{r['looks']} look(s) of at most {r['max_looks']}, each at {100 * r['confidence']:.4g}%"
                 if "looks" in r else f"one planned look at {100 * r['confidence']:.4g}%")
        verdict = ("it agrees (within on every quantity)." if r["agree"] else
                   "it disagrees (outside): not certified." if outside else
                   f"a quantity is still unresolved{' (' + r['stopped'] + ')' if r.get('stopped') else ''}: "
                   "not certified.")
        lines = [f"## Re-validation of {spec}", "",
                 f"{r['runs']} fresh LAMMPS seeds ({r['seeds'][0]} .. {r['seeds'][-1]}, none used by the search) "
                 f"against the same reference runs, {looks}, beside the search's last look at "
                 f"{100 * r['search_confidence']:.4g}%: " + verdict, "",
                 "| quantity | search: D (interval), runs | fresh seeds: D (interval), runs | fresh verdict |",
                 "| --- | --- | --- | --- |"]
        for q, v in r["quantities"].items():
            s, f = v["search"], v["fresh"]
            left = f"{_pct(s['difference'])} ({_pct(s['low'])} .. {_pct(s['high'])}), {s['lammps_runs']}" if s else "-"
            lines.append(f"| {_name(q)} | {left} | {_pct(f['difference'])} ({_pct(f['low'])} .. {_pct(f['high'])}), "
                         f"{f['lammps_runs']} | {f['verdict']} |")
        return lines + [""]


def revalidate(search, key: str, scene: Scene, runs_dir, run, values_of, left_s: float, jobs: int) -> dict:
    """Re-run certified candidate ``key`` (``scene``: its scene) on as many fresh seeds as the search gave
    it, and, while a quantity is unresolved on them (neither within nor outside) and the budget has room,
    on as many again, up to :data:`REVALIDATION_LOOKS` looks, each at the Bonferroni-corrected confidence
    over those looks (the search's rule, so stopping at the first resolved look keeps the error rate).
    A batch runs only if its predicted wall time fits in what is left of ``left_s`` [s]; ``run(tasks)``
    makes them (summaries by key), ``values_of(tasks, summaries)`` gives {seed: {quantity: value}}."""
    c = search.candidates[key]
    per_look = len(c.runs)
    confidence = sequential.look_confidence(REVALIDATION_LOOKS, CONFIDENCE)
    fresh: dict = {}
    result = None
    for look in range(REVALIDATION_LOOKS):
        seeds = fresh_seeds(scene.run.seed, per_look * (look + 1))[per_look * look:]
        tasks = [RunTask(f"{key}_fresh{s}", scene.with_overrides({"run.seed": s}, source="tradeoff"), "lammps",
                         runs_dir / f"{key}_fresh{s}") for s in seeds]
        need = math.ceil(len(tasks) / max(jobs, 1)) * c.cost
        if need > left_s:
            if result is None:
                return not_run(key, f"the budget has {max(left_s, 0):.0f} s left", need)
            result["stopped"] = f"the budget had {max(left_s, 0):.0f} s left for look {look + 1} ({need:.0f} s)"
            break
        started = time.monotonic()
        fresh.update(values_of(tasks, run(tasks)))
        left_s -= time.monotonic() - started
        result = dict(revalidation(search, key, fresh, confidence), looks=look + 1, max_looks=REVALIDATION_LOOKS)
        if result["agree"] or any(v["fresh"]["verdict"] == "outside" for v in result["quantities"].values()):
            break
    return result
