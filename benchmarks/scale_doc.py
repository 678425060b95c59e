"""docs/scale.md, written from the results of benchmarks/scale.py (scale.json).

:func:`page` makes the whole page from the results dict, the scene it grew and two optional
neighbours of scale.json in the same directory (reference.json of ``python benchmarks/reference.py``,
lammps.json of ``python benchmarks/lammps.py``: a sentence that quotes them is left out without
them).  Every number in the page is computed here from those; every sentence whose truth
depends on the measurement is said only when the measurement says it (the shared-machine
warning above :data:`LOAD_SHARED`, the load reading of a 2-rank run slower than 1 rank, the
cache reading of a speed-up above 2, ...).  The physics that states no measured number is
fixed prose.  ``python benchmarks/scale.py`` writes it after a run and with ``--rederive``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from granlmp.scene import Scene

DEFAULT_DOC = Path(__file__).resolve().parents[1] / "docs" / "scale.md"
#: The 1-minute load average above which the page calls the machine shared.
LOAD_SHARED = 1.5
#: The cluster node of the page's example: cores and memory [bytes].
NODE_CORES, NODE_BYTES = 32, 32 * 2**30
#: The rank count of the page's LAMMPS estimate on a cluster.
CLUSTER_RANKS = 1000
#: Atoms per rank below which the domain decomposition of a dilute gas stops paying: a rule
#: of thumb for short-range pair styles, not measured here.
MIN_ATOMS_PER_RANK = 3000
MIB, GIB = 2**20, 2**30


def duration(seconds: float) -> str:
    """``seconds`` in the largest unit of which it is at least 2, to 3 significant figures."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def sci(x: float, digits: int = 3) -> str:
    """``x`` as "1.28 x 10^14" (``digits`` significant figures; "10^5" for a bare power of ten)."""
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    if float(mantissa) == 1.0:
        return f"10^{int(exponent)}"
    return f"{mantissa} x 10^{int(exponent)}"


def count(n: int) -> str:
    """A disk count: "10^6" for a power of ten, "1,500" otherwise."""
    k = math.log10(n) if n > 0 else 0.5
    return f"10^{round(k)}" if k == round(k) else f"{n:,}"


def per_disk(b: float) -> str:
    """Bytes per disk: "862 B", "2.3 kB", "17 kB"."""
    return f"{b:.0f} B" if b < 1000 else f"{b / 1e3:.2g} kB"


def listed(items) -> str:
    """"a", "a and b", "a, b and c"."""
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + f" and {items[-1]}"


def ranks(r: int) -> str:
    """"1 rank", "2 ranks"."""
    return f"{r} rank{'s' if r != 1 else ''}"


def about(x: float) -> str:
    """``x`` to 2 significant figures, written out ("3,000", "4,500")."""
    return f"{float(f'{x:.2g}'):,.0f}"


def _keyed(d: dict) -> dict:
    """A dict keyed by integers (JSON turns them into strings)."""
    return {int(k): v for k, v in d.items()}


def machine_loads(results: dict) -> list[float]:
    """The 1-minute load averages recorded: at the script's start and end and before each case."""
    m = results["machine"]
    return [m["load_before"][0], m["load_after"][0]] + [c["load_average"] for c in results["cases"]]


def _reference_cost(reference: dict | None) -> float | None:
    """The exact engine's wall time per collision in benchmarks/results/reference.json (steady N = 1000)."""
    steady = (reference or {}).get("steady_n1000_compiled")
    return steady["wall_s"] / steady["collisions"] if steady else None


def _lammps_idle_speedup(lammps: dict | None):
    """(N, 2-rank over 1-rank rate of `granlmp run` with the mean free path, load at start) from lammps.json."""
    cases = {(c["n_particles"], c["ranks"]): c for c in (lammps or {}).get("cases", [])}
    both = sorted(n for n, r in cases if r == 1 and (n, 2) in cases)
    if not both:
        return None
    n = both[-1]
    return n, cases[(n, 2)]["engine_mfp_median"] / cases[(n, 1)]["engine_mfp_median"], lammps["load_average_at_start"][0]


def page(base: Scene, results: dict, *, exact_interval: float, lammps_interval: float, rss_sample_s: float,
         reference: dict | None = None, lammps: dict | None = None) -> str:
    """docs/scale.md from scale.json's ``results`` (with ``derived``), for the scene ``base`` it grew.

    ``exact_interval`` and ``lammps_interval`` are the short runs' sample intervals (a case's own
    ``sample_interval`` wins when recorded), ``rss_sample_s`` the memory probe's period."""
    d = results["derived"]
    exact = {c["n_particles"]: c for c in results["cases"] if c["engine"] == "reference"}
    lmp = {(c["n_particles"], c["ranks"]): c for c in results["cases"] if c["engine"] == "lammps"}
    sizes = sorted(exact)
    lo, hi = sizes[0], sizes[-1]
    speed = _keyed(d["speedup_2_ranks"])
    serial = _keyed(d["serial_fraction_2_ranks"])
    ext = {e["n_particles"]: e for e in d["extrapolated"]}
    slower = [n for n in sizes if speed[n]["loop"] < 1.0]
    sections = [_intro(base, results, sizes, exact, lmp, exact_interval, lammps_interval),
                _load(results, sizes, exact, slower),
                _measured(results, sizes, exact, lmp),
                _memory(base, results, lo, hi, exact, lmp, rss_sample_s),
                _cost(base, results, lo, hi, exact, lmp, speed, exact_interval, reference),
                _paper(base, results, sizes, ext, slower, hi),
                _cluster(results, sizes, exact, lmp, speed, serial, ext, slower, lammps)]
    return "\n\n".join(sections) + "\n"


def _intro(base, results, sizes, exact, lmp, exact_interval, lammps_interval) -> str:
    s, a, hi = base.system, results["anchor"], sizes[-1]
    e, l1 = exact[hi], lmp[(hi, 1)]
    e_int = e.get("sample_interval", exact_interval)
    l_int = l1.get("sample_interval", lammps_interval)
    measured = ["profiles"] + (["mean free path"] if base.measure.mean_free_path else []) + \
        (["velocity histograms"] if base.measure.velocity_histograms else [])
    names = listed(count(n) for n in sizes)
    peak = max(c["peak_rss_bytes"] for c in results["cases"])
    owner = max(results["cases"], key=lambda c: c["peak_rss_bytes"])
    who = "the exact engine" if owner["engine"] == "reference" else f"LAMMPS on {ranks(owner['ranks'])}"
    memory = results["machine"].get("memory_bytes")
    of_machine = f" of the machine's {memory / GIB:.0f} GiB" if memory else ""
    text = (
        "# The Figs. 5-9 scene at N = 10^6: what it costs each engine\n\n"
        "Generated by `python benchmarks/scale.py` after its runs, or from the "
        "committed results without running anything by `python benchmarks/scale.py --rederive`; do not edit "
        "by hand (`tests/test_scale_doc.py` checks that it is what the generator makes).\n\n"
        f"`python benchmarks/scale.py` ({results['script_wall_s'] / 60:.0f} minutes here) "
        f"grows the scene of `{results['base_scene']}` (area fraction {base.area_fraction:.2g}, r = {s.restitution:g}, "
        f"{base.heated_wall.kind} wall, L/W = {s.length / s.width:.1f}, N = {s.n_particles:,}) to N = {names} "
        "disks at the same area fraction and aspect ratio (L and W times "
        f"sqrt(N / {s.n_particles:,}): {e['length']:.0f} x {e['width']:.0f} at {count(hi)}). Each size runs a short "
        f"time from the scene's initial state (uniform, T = {s.initial_temperature:g}) as `granlmp run` in a fresh "
        f"process: the exact engine for {e['simulated_time']:g} time units ({e['simulated_time'] / e_int:.0f} samples, "
        f"{e['collisions'] / hi:.2g} collisions per disk), LAMMPS for {l1['simulated_time']:g} time units "
        f"({l1['steps']} steps, {l1['simulated_time'] / l_int:.0f} samples) on 1 and on 2 ranks, with the scene's "
        f"measurements ({', '.join(measured)}). The scene as it is (N = {a['n_particles']:,}, {a['run_time']:g} time "
        "units) also runs in full on the exact engine. The numbers are in `benchmarks/results/scale.md` and "
        "`scale.json`; this page reads them.\n\n"
        "Every size runs the same simulated time, so the gas is in the same state at every N (the heated wall's "
        "influence has not crossed the box): what differs between sizes is the cost of the algorithm and of the "
        f"memory it reads. The dilute geometry of Figs. 5-9 fits at {count(hi)} (a peak of {peak / GIB:.2g} GiB"
        f"{of_machine}, {who})")
    return text + (", so the dense Fig. 4 geometry is not needed to reach it." if hi >= 10**6 else ".")


def _load(results, sizes, exact, slower) -> str:
    loads, cpus = machine_loads(results), results["machine"]["cpus"]
    ratio = [exact[n]["wall_s_per_collision"] / exact[n]["cpu_s_per_collision"] for n in sizes]
    where = (" (the 1-minute load average at the script's start and end and before each case; the load before a case "
             "also holds the tail of the script's own previous case)")
    if max(loads) <= LOAD_SHARED:
        return (f"The load average stayed between {min(loads):.1f} and {max(loads):.1f} on the machine's {cpus} "
                f"cores{where}, at or below {LOAD_SHARED:g}, the threshold above which this page calls the machine "
                f"shared; the exact engine's wall time per collision is {min(ratio):.2f} to {max(ratio):.2f} times "
                "its CPU time.")
    text = (f"**The machine was shared**: the load average was {min(loads):.1f} to {max(loads):.1f} on its {cpus} "
            f"cores while the script ran{where}, above {LOAD_SHARED:g}, the threshold above which this page calls "
            "the machine shared. The exact engine's CPU time per collision is the reliable number; its wall time "
            f"per collision is {min(ratio):.1f} to {max(ratio):.1f} times that.")
    if slower:
        text += (f" The 2-rank LAMMPS numbers at N = {listed(count(n) for n in slower)}, slower than 1 rank, "
                 "measure the load more than LAMMPS (see below).")
    return text


def _measured(results, sizes, exact, lmp) -> str:
    d = results["derived"]
    lo, hi = sizes[0], sizes[-1]
    growth_l = _keyed(d["growth_lammps_per_atom_step"])
    marginal = d["marginal_bytes_per_disk"]
    head = "| | " + " | ".join(f"N = {count(n)}" if i == 0 else count(n) for i, n in enumerate(sizes)) + \
        f" | growth {count(lo)} → {count(hi)} |"
    rows = [head, "|" + " --- |" * (len(sizes) + 2)]

    def row(label, cells, last):
        rows.append(f"| {label} | " + " | ".join(cells) + f" | {last} |")

    def rss(c):
        return f"{c['peak_rss_bytes'] / MIB:.0f} MiB ({per_disk(c['rss_bytes_per_disk'])})"
    row("exact engine, CPU per collision", [f"{exact[n]['cpu_s_per_collision'] * 1e6:.3g} µs" for n in sizes],
        f"{d['growth_exact_per_collision_cpu']:.1f}x")
    row("exact engine, wall per collision (the run loop)",
        [f"{exact[n]['wall_s_per_collision'] * 1e6:.3g} µs" for n in sizes], f"{d['growth_exact_per_collision']:.1f}x")
    row("exact engine, peak RSS (per disk)", [rss(exact[n]) for n in sizes],
        f"{per_disk(marginal['reference'])} per added disk")
    for r in (1, 2):
        row(f"LAMMPS {ranks(r)}, wall per atom-step (loop)",
            [f"{lmp[(n, r)]['loop_s_per_atom_step'] * 1e9:.3g} ns" for n in sizes], f"{growth_l[r]:.1f}x")
    row("LAMMPS 2 ranks, peak RSS (per disk)", [rss(lmp[(n, 2)]) for n in sizes],
        f"{per_disk(marginal['lammps_2_ranks'])} per added disk")
    return "## Measured\n\n" + "\n".join(rows)


def _memory(base, results, lo, hi, exact, lmp, rss_sample_s) -> str:
    marginal = results["derived"]["marginal_bytes_per_disk"]
    m_l1 = (lmp[(hi, 1)]["peak_rss_bytes"] - lmp[(lo, 1)]["peak_rss_bytes"]) / (hi - lo)
    fixed_e = exact[lo]["peak_rss_bytes"] - marginal["reference"] * lo
    fixed_l = lmp[(lo, 1)]["peak_rss_bytes"] - m_l1 * lo
    dominate = fixed_e > exact[lo]["peak_rss_bytes"] / 2 and fixed_l > lmp[(lo, 1)]["peak_rss_bytes"] / 2
    e, skin = exact[hi], base.lammps.skin
    bin_width = (1.0 + skin) / 2  # LAMMPS's default: half the neighbour cutoff, d + skin
    bins = e["length"] * e["width"] / bin_width**2
    return (
        f"Memory: the peak resident memory of the run's whole process tree (the ranks and mpiexec with it), sampled "
        f"every {rss_sample_s:g} s. At {count(lo)} "
        + ("the interpreter, numba and LAMMPS dominate" if dominate else "the interpreter, numba and LAMMPS take")
        + f": the peak less what the disks add is {fixed_e / MIB:.0f} MiB of {exact[lo]['peak_rss_bytes'] / MIB:.0f} "
        f"MiB for the exact engine, {fixed_l / MIB:.0f} MiB of {lmp[(lo, 1)]['peak_rss_bytes'] / MIB:.0f} MiB for one "
        "LAMMPS process. What one more disk costs is the growth between sizes: "
        f"{per_disk(marginal['reference'])} on the exact engine (the engine's arrays, Simulation.state_bytes(), and what the placement and the sampler keep beside them) "
        f"and {per_disk(marginal['lammps_2_ranks'])} on LAMMPS on 2 ranks ({per_disk(m_l1)} on 1), part of which "
        "follows the box's area rather than N (LAMMPS bins its whole box for the neighbour lists, bins "
        f"{bin_width:.2g} d wide, half of d plus the skin of {skin:g} d: about {sci(bins, 2)} bins at {count(hi)} in "
        "this dilute box, an estimate; a denser box of the same N needs fewer).")


def _cost(base, results, lo, hi, exact, lmp, speed, exact_interval, reference) -> str:
    d = results["derived"]
    growth_l = _keyed(d["growth_lammps_per_atom_step"])
    state = [d["marginal_bytes_per_disk"]["reference"] * n for n in (lo, hi)]
    e_lo = exact[lo]
    interval = e_lo.get("sample_interval", exact_interval)
    text = (f"Cost: the exact engine's cost per collision grows {d['growth_exact_per_collision_cpu']:.1f}x per CPU "
            f"second from {count(lo)} to {count(hi)} ({d['growth_exact_per_collision']:.1f}x per wall second). Its "
            f"state (the memory one more disk adds, times N) grows from {state[0] / 1e6:.2g} MB, the size of a "
            f"processor's caches, to {state[1] / 1e6:.3g} MB, where most events read main memory at random "
            "(docs/reference_engine.md, \"Speed\", measures that effect on its own).")
    ref = _reference_cost(reference)
    cpu_lo = e_lo["cpu_s_per_collision"]
    if ref is not None and cpu_lo > ref:
        text += (f" Its cost at this density is {cpu_lo * 1e6:.2g} µs per collision (CPU, {count(lo)}) against "
                 f"{ref * 1e6:.2g} µs in benchmarks/results/reference.md (the steady N = 1000 case, in a denser box), "
                 "because a disk crosses many cells between two collisions at area fraction "
                 f"{base.area_fraction:.2g}, and because the scene samples all disks every {interval:g} time units "
                 f"while only {e_lo['collisions_per_disk_per_time'] * interval:.2g} collisions per disk happen in "
                 "between.")
    g1, g2, s_hi = growth_l[1], growth_l[2], speed[hi]["loop"]
    flat = "nearly flat on 2 ranks" if g2 < 1.5 else "grows on 2 ranks"
    text += f" LAMMPS's loop cost per atom-step is {flat} ({g2:.1f}x) and grows {g1:.1f}x on 1 rank"
    if s_hi > 2 and g1 > g2:
        text += (f": at {count(hi)} one rank's atoms and bins no longer fit its caches, while each of 2 ranks holds "
                 f"half (the {s_hi:.2f}x speed-up at {count(hi)} is above 2 for that reason).")
    else:
        text += f"; the speed-up on 2 ranks at {count(hi)} is {s_hi:.2f}x."
    o1, o2 = lmp[(hi, 1)]["outside_loop_s_per_interval"], lmp[(hi, 2)]["outside_loop_s_per_interval"]
    before = {k: c["process_wall_s"] - c["run_wall_s"] for k, c in
              (("exact", exact[hi]), ("1", lmp[(hi, 1)]), ("2", lmp[(hi, 2)]))}
    text += (" Outside the loop, rank 0's work between intervals (the gather of all atoms, the sampler, the event "
             f"files, the checkpoints) took {o2:.2g} s per interval at {count(hi)} on 2 ranks and {o1:.2g} s on 1 "
             "(an upper bound: the short run's set-up is counted in it). Outside the run itself, the process spends "
             f"{before['exact']:.0f} s (exact engine) and {before['1']:.0f} s and {before['2']:.0f} s (LAMMPS, 1 and 2 "
             f"ranks) at {count(hi)}, on the interpreter's start, the initial placement and, for LAMMPS, the data "
             "file: the \"process wall\" of scale.json less the run's wall time.")
    return text


def _paper(base, results, sizes, ext, slower, hi) -> str:
    d, a, run, lc = results["derived"], results["anchor"], base.run, base.lammps
    rate, run_time = d["steady_collisions_per_disk_per_time"], d["run_time"]
    big = ext[hi]
    rows = ["| N | exact engine, wall (CPU) | LAMMPS, 1 rank | LAMMPS, 2 ranks |", "| --- | --- | --- | --- |"]
    for n in sizes:
        e = ext[n]
        mark = " (slower than 1 rank: the load)" if n in slower else ""
        rows.append(f"| {count(n)} | {duration(e['reference_wall_s'])} ({duration(e['reference_cpu_s'])}) "
                    f"| {duration(e['lammps_1_rank_wall_s'])} | {duration(e['lammps_2_ranks_wall_s'])}{mark} |")
    best_ranks = 1 if big["lammps_1_rank_wall_s"] < big["lammps_2_ranks_wall_s"] else 2
    best = big[f"lammps_{best_ranks}_rank{'s' if best_ranks > 1 else ''}_wall_s"]
    f = math.sqrt(hi / a["n_particles"])
    return (
        "## The paper's measurement at N\n\n"
        f"The scene as it is runs {run_time:g} time units ({run.equilibration_time:g} of equilibration, "
        f"{run.sampling_time:g} of sampling). On the exact engine at N = {a['n_particles']:,} that is "
        f"{a['collisions'] / 1e6:.3g} million collisions in {a['run_wall_s']:.1f} s; in the steady state the disks "
        f"collide {rate:.3g} times per disk per time unit. The same run at N needs:\n\n"
        f"- exact engine: {rate:.3g} x N x {run_time:g} collisions, {sci(big['collisions'], 2)} at N = {count(hi)};\n"
        f"- LAMMPS: N x {run_time:g} / dt atom-steps, dt = {sci(d['timestep'])} ({lc.normal_model}, "
        f"k = {sci(lc.stiffness)}, {lc.steps_per_contact:g} steps per contact): {sci(big['atom_steps'])} atom-steps "
        f"at N = {count(hi)} ({sci(big['atom_steps'] / hi)} steps).\n\n"
        "At the measured costs (LAMMPS: the loop at its cost per atom-step, plus the measured time outside the loop "
        f"per interval for each of the scene's {big['intervals']:.0f} sample intervals):\n\n" + "\n".join(rows) + "\n\n"
        f"So at N = {count(hi)} the exact engine does the paper's measurement in {duration(big['reference_cpu_s'])} "
        f"to {duration(big['reference_wall_s'])} on one core (its CPU and its wall time here); LAMMPS at its better "
        f"rate ({ranks(best_ranks)}) takes {duration(best)}, "
        f"{best / big['reference_wall_s']:.0f} times the exact engine's wall time. Both are lower bounds, for two "
        "reasons:\n\n"
        f"- **Relaxation.** The box is {f:.3g} times longer. Heat from the wall crosses it at the speed of sound "
        f"({f:.3g} times as long), or by diffusion ({f:.3g}^2 = {f * f:.3g} times as long), so the "
        f"{run.equilibration_time:g} time units of equilibration that suffice at N = {a['n_particles']:,} are not "
        f"enough at {count(hi)}, and the run is longer in proportion on both engines.\n"
        "- **The state.** The bigger box is many more mean free paths long, so at "
        f"r = {base.system.restitution:g} its steady state is cooler and denser at the far wall than the scene's. The "
        "exact engine's collisions per disk grow with the density there (the "
        f"{rate:.3g} of N = {a['n_particles']:,} is a lower bound), while LAMMPS's atom-steps do not depend on the "
        "state (its cost per step grows only mildly with the contacts).")


def _cluster(results, sizes, exact, lmp, speed, serial, ext, slower, lammps) -> str:
    d, hi, cpus = results["derived"], sizes[-1], results["machine"]["cpus"]
    big, e_hi = ext[hi], exact[hi]
    marginal = d["marginal_bytes_per_disk"]["reference"]
    seeds = min(NODE_CORES, int(NODE_BYTES // e_hi["peak_rss_bytes"]))
    limit = "memory is not the limit" if seeds == NODE_CORES else "memory is the limit"
    n10 = 10 * hi
    mem10 = e_hi["peak_rss_bytes"] + marginal * (n10 - hi)
    fits = "fits one node" if mem10 < NODE_BYTES else "does not fit one node"
    hours = f"{duration(big['reference_cpu_s'])} to {duration(big['reference_wall_s'])}"
    exact_part = (
        "## What a cluster of M nodes buys each engine\n\n"
        "**Exact engine: independent ensembles.** One run is serial and its event sequence cannot be split: M nodes "
        "of c cores do not make one run shorter. They run M x c independent runs (seeds, or the points of a sweep) "
        "at once, each in the time of one: with `--scheduler` (docs/cluster.md) a sweep's runs go to the cluster's "
        f"workers. At N = {count(hi)} one run of the paper's measurement takes {hours} of one core and "
        f"{e_hi['peak_rss_bytes'] / GIB:.2g} GiB, so a node of {NODE_CORES} cores and {NODE_BYTES / GIB:.0f} GiB runs "
        f"{seeds} seeds of it at once ({limit}), and the error of the ensemble mean falls as 1/sqrt(M c). Because one "
        f"more disk adds about {per_disk(marginal)} to the run's peak, even N = {count(n10)} ({mem10 / GIB:.2g} GiB: the peak at "
        f"{count(hi)} and {per_disk(marginal)} per added disk) {fits}; its run takes {n10 // hi} times as many "
        "collisions, at a cost per collision that "
        + ("keeps growing with the memory read." if d["growth_exact_per_collision_cpu"] > 1 else
           "did not grow from the smallest to the largest N here."))
    s_hi, w_hi, f_hi = speed[hi]["loop"], speed[hi]["wall"], serial[hi]["loop"]
    b1 = f"- What we measured from 1 to 2 ranks: at N = {count(hi)}, {s_hi:.2f}x on the loop ({w_hi:.2f}x on the whole run)"
    if s_hi > 2:
        b1 += ", above 2 because each rank's half fits its caches better"
    b1 += f"; Amdahl's serial fraction from it is {f_hi:.2g}"
    b1 += (f": two ranks give no measured bound on the strong scaling at {count(hi)}." if f_hi == 0 else
           f", a cap of {1 / f_hi:.3g}x on the speed-up." if f_hi < 1 else
           ": the 2-rank run was slower, the load on this machine.")
    smaller = [n for n in sizes if n != hi]
    if smaller:
        loads = listed(f"{lmp[(n, 2)]['load_average']:.1f}" for n in smaller)
        ups = listed(f"{speed[n]['loop']:.2f}x" for n in smaller)
        b1 += (f" At N = {listed(count(n) for n in smaller)} the 2-rank runs were "
               f"{ups} as fast as 1 rank, at load averages of "
               f"{loads} on this {cpus}-core machine")
        b1 += (f"; at {listed(count(n) for n in slower)} slower than 1 rank, which is the load, not LAMMPS." if slower
               else ".")
    idle = _lammps_idle_speedup(lammps)
    if idle:
        n_l, s_l, load_l = idle
        b1 += (f" benchmarks/results/lammps.md measures {s_l:.2f}x at N = {count(n_l)} (its box is denser; "
               f"`granlmp run` with the mean free path) at a load average of {load_l:.2f} at its start.")
    o = min(lmp[(hi, r)]["outside_loop_s_per_interval"] for r in (1, 2))
    steps = d["run_time"] / big["intervals"] / d["timestep"]
    c1 = lmp[(hi, 1)]["loop_s_per_atom_step"]
    loop_interval = c1 * hi * steps
    s_amdahl = o / (o + loop_interval)
    serial_s = o * big["intervals"]
    b2 = (f"- The serial part we can measure is rank 0's work between intervals: at most {o:.2g} s per sample "
          f"interval at {count(hi)} (the smaller of the 1- and 2-rank runs' time outside the loop), against "
          f"{about(loop_interval)} s of loop per interval on 1 rank ({c1 * 1e6:.2g} µs x {count(hi)} atoms x "
          f"{steps:.0f} steps). Amdahl's law with s = {o:.2g} / ({o:.2g} + {about(loop_interval)}) = {sci(s_amdahl, 2)} "
          f"caps the speed-up at about {about(1 / s_amdahl)} ranks, and spends at most {o:.2g} s x "
          f"{big['intervals']:.0f} intervals = {duration(serial_s)} of the run in it at any P.")
    cap = hi / MIN_ATOMS_PER_RANK
    b3 = ("- The limits we did not measure here come first: the communication of the ghost atoms of each slab, which "
          "in a gas this dilute (few contacts per atom, little work per atom-step) stops paying below a few thousand "
          f"atoms per rank (a rule of thumb, not measured here; this page takes {MIN_ATOMS_PER_RANK:,}); and the load "
          "imbalance of the steady state, whose disks gather at the far wall, so that the ranks of the hot, dilute "
          "end idle unless LAMMPS rebalances the slabs (heated_box.in does not). At "
          f"{count(hi)} atoms that puts the range where domain decomposition can still pay at up to about "
          f"{cap:.0f} ranks.")
    rate2 = 1.0 / lmp[(hi, 2)]["loop_s_per_atom_step"]
    loop_p = big["atom_steps"] / (CLUSTER_RANKS * rate2 / 2)
    beyond = (f" (more ranks than the {cap:.0f} above, so an optimistic bound)" if CLUSTER_RANKS > cap else "")
    cheaper = min(min(e["lammps_1_rank_wall_s"], e["lammps_2_ranks_wall_s"]) / e["reference_wall_s"]
                  for e in d["extrapolated"])
    last = (f"At {CLUSTER_RANKS:,} ranks with the 2-rank rate per rank ({rate2 / 1e6:.2g} M atom-steps per second for 2 "
            f"ranks, {rate2 / 2e6:.2g} M per rank) and perfect scaling{beyond}, the {sci(big['atom_steps'])} atom-steps "
            f"take {duration(loop_p)} of loop, and with rank 0's work between intervals (at most "
            f"{duration(serial_s)}) {duration(loop_p)} to {duration(loop_p + serial_s)}: a whole cluster for what the "
            f"exact engine does on one core in {hours}.")
    if cheaper > 1:
        last += (f" At every size here the exact engine on one core is faster than LAMMPS on 1 or 2 ranks (by "
                 f"{cheaper:.0f} times at the least), so for this dilute scene it is the engine to use; LAMMPS's domain "
                 "decomposition is worth its cost for dense systems, where the exact engine's collision rate (and its "
                 "inelastic collapse) makes every time unit expensive (docs/tradeoff/).")
    lammps_part = ("**LAMMPS: domain decomposition.** One run spreads over the ranks of the whole cluster "
                   "(`granlmp run ... --launcher \"srun -n P\"`, docs/cluster.md), each rank holding a slab of the box. "
                   "The run's wall time is its atom-steps over P times the per-rank rate, as long as the decomposition "
                   "scales:\n\n" + "\n".join((b1, b2, b3)))
    return exact_part + "\n\n" + lammps_part + "\n\n" + last


def neighbours(json_path: Path) -> dict:
    """reference.json and lammps.json beside scale.json, those that exist."""
    out = {}
    for key in ("reference", "lammps"):
        p = Path(json_path).with_name(f"{key}.json")
        if p.is_file():
            out[key] = json.loads(p.read_text())
    return out
