"""The exact kernel's event queue chosen by measurement: the tournament tree against Paul's calendar queue.

``python benchmarks/event_queue.py [--n 1000,10000,100000] [--repeat 3] [--out benchmarks/results/event_queue]``
from the checkout's root: on the peer benchmark's elastic gas (area fraction 0.3, r = 1, specular walls,
flights on) collisions per CPU second of core.advance and of its calendar-queue copy
(benchmarks/calendar_queue.py), interleaved, order alternating, and ns per update of each queue alone
replaying one recorded key sequence; the bit-for-bit check of the copy; results to OUT.json and OUT.md
(each written to a temporary file and renamed) and the verdict printed.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path (its lammps.py would be
    HERE = Path(__file__).resolve().parent  # found as the LAMMPS Python module): the checkout's root instead
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
    sys.path.insert(0, str(HERE.parent))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.calendar_queue import (Q_HS, Q_JUMPS, Q_RESCANS, cal_advance, cq_build, cq_min,  # noqa: E402
                                       cq_update, new_queue, queue_args)
from benchmarks.peer_edmd import _sizes  # noqa: E402
from benchmarks.reference_rates import bench_scene, machine, new_simulation  # noqa: E402
from granlmp.paths import write_text  # noqa: E402
from granlmp.rundir import write_json  # noqa: E402
from reference_sim import core  # noqa: E402
from reference_sim.simulation import _KERNEL_ORDER  # noqa: E402

DEFAULT_OUT = Path("benchmarks/results/event_queue")
jit = numba.njit(cache=True, _nrt=False)
#: bucket widths tried in the replay, in mean intervals between events; the kernels use the fastest
WIDTHS = (0.5, 1.0, 2.0, 4.0)
#: the calendar must beat the tree by this factor (median over rounds, every round above 1) to be worth a switch
WIN = 1.05
#: the bit-for-bit checks: (N, r, heated wall)
CHECKS = ((200, 1.0, "specular"), (200, 0.9, "thermal"), (2000, 1.0, "specular"), (2000, 0.9, "thermal"))


def event_interval(sim) -> float:
    """Mean simulated time between consecutive events [time], measured on the events so far; before
    any, the mean lead of the pending events over N (one pending event per disk)."""
    c = sim.counters()
    if c["events"] > 0 and sim.time > 0.0:
        return sim.time / c["events"]
    st = sim.kernel_arrays()
    lead = np.minimum(st["coll_t"], st["cross_t"]) - sim.time
    return float(np.mean(lead[np.isfinite(lead)])) / sim.n


def calendar_for(sim, width_scale: float, interval: float | None = None) -> dict:
    """A calendar queue over ``sim``'s pending events now: N buckets (rounded up to a power of 2)
    ``width_scale`` mean event intervals wide, the first starting at the current time."""
    st = sim.kernel_arrays()
    q = new_queue(sim.n)
    q["width"] = width_scale * (event_interval(sim) if interval is None else interval)
    cq_build(np.minimum(st["coll_t"], st["cross_t"]), sim.time, q["width"], *queue_args(q))
    return q


def rebuild_tree(sim) -> None:
    """The tournament tree from the pending events (after the calendar kernel ran, leaving it stale)."""
    st = sim.kernel_arrays()
    n, m = sim.n, int(st["iprm"][core.I_TREE])
    st["key"][m:m + n] = np.minimum(st["coll_t"], st["cross_t"])
    core.tree_build(st["tree"], st["key"], n, m)


def run_to(sim, t_stop: float, q: dict | None = None) -> int:
    """Advance to ``t_stop`` with core.advance, or with the calendar kernel on ``q`` (rebuilt when the
    simulation re-sorts its disks, which renumbers them); flights taken as the buffer fills."""
    while True:
        if q is None:
            code = sim.advance(t_stop, 10 ** 12)
        else:
            before = sim.order
            sim._resort_if_due()  # what sim.call does first, so that the queue follows a re-sort
            if sim.order is not before:
                q.update(calendar_for(sim, 1.0, q["width"]))
            code = sim.call(cal_advance, float(t_stop), 10 ** 12, *queue_args(q))
        if code != core.FLUSH_FLIGHTS:
            return code
        sim.take_flights()


def same_as_core(n: int, restitution: float, kind: str, events: int = 20_000) -> dict:
    """core.advance and the calendar kernel from one start to the first unit time after ``events``
    events: every kernel array bit for bit (the tree rebuilt from the calendar run's pending events)."""
    scene = bench_scene(n, restitution=restitution, kind=kind)
    a, b = new_simulation(scene), new_simulation(scene)
    t, code_a = 0.0, core.DONE
    while a.counters()["events"] < events and code_a == core.DONE:
        t += 1.0
        code_a = run_to(a, t)
    q = calendar_for(b, 1.0)
    code_b = run_to(b, t, q)
    rebuild_tree(b)
    sa, sb = a.kernel_arrays(), b.kernel_arrays()
    differ = [k for k in _KERNEL_ORDER if not np.array_equal(np.asarray(sa[k]), np.asarray(sb[k]))]
    return {"n": n, "restitution": restitution, "heated_wall": kind, "events": a.counters()["events"],
            "codes": [int(code_a), int(code_b)], "differ": differ, "same": not differ and code_a == code_b}


@jit
def record_tape(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t, cross_dir,
                key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t,
                stress, urand, acc, cnt, prm, iprm, tape_i, tape_k, tpos):
    """core.advance one event at a time, onto the tape: each event's root (-1 - disk, time), then each
    update of the tree that event made (disk, new key), until the tape is full."""
    m = iprm[core.I_TREE]
    pos = tpos[0]
    while pos + 3 <= len(tape_i):
        i = tree[1]
        p = partner[i]
        c0 = cnt[core.C_COLLISIONS]
        tape_i[pos] = -1 - i
        tape_k[pos] = key[1]
        code = core.advance(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t,
                            cross_dir, key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x,
                            buf_len, buf_t, stress, urand, acc, cnt, prm, iprm, math.inf, 1)
        if code != core.MAX_EVENTS:
            tpos[0] = pos
            return code
        tape_i[pos + 1] = i
        tape_k[pos + 1] = key[m + i]
        pos += 2
        if cnt[core.C_COLLISIONS] > c0:
            tape_i[pos] = p
            tape_k[pos] = key[m + p]
            pos += 1
        tpos[0] = pos
    return core.MAX_EVENTS


def make_tape(sim, length: int) -> dict:
    """The key sequence of the next events of ``sim`` (core.advance's own): the keys at the start, the tape."""
    rebuild_tree(sim)
    st = sim.kernel_arrays()
    keys0 = np.minimum(st["coll_t"], st["cross_t"])
    t0 = sim.time
    tape_i, tape_k, tpos = np.zeros(length, dtype=np.int64), np.zeros(length), np.zeros(1, dtype=np.int64)
    period, sim.resort_period = sim.resort_period, 0  # a re-sort would renumber the disks mid-tape
    try:
        while sim.call(record_tape, tape_i, tape_k, tpos) != core.MAX_EVENTS:
            sim.take_flights()
    finally:
        sim.resort_period = period
    k = int(tpos[0])
    return {"keys0": keys0, "t0": t0, "tape_i": tape_i[:k], "tape_k": tape_k[:k]}


@jit
def replay_tree(tape_i, tape_k, tree, key, m):
    """The tape on the tournament tree: every root read, every update replayed; returns the roots
    that differ from the tape's."""
    bad = 0
    for e in range(len(tape_i)):
        j = tape_i[e]
        if j < 0:
            if tree[1] != -1 - j or key[1] != tape_k[e]:
                bad += 1
        else:
            key[m + j] = tape_k[e]
            core.tree_update(tree, key, m, j)
    return bad


@jit
def replay_calendar(tape_i, tape_k, count_ties, ck, rec, heap, bhead, qi, qf):
    """The tape on the calendar queue; returns (roots that differ from the tape's, roots whose key
    another disk shares, counted only with ``count_ties``: equal keys share the current bucket's heap)."""
    bad = 0
    ties = 0
    for e in range(len(tape_i)):
        j = tape_i[e]
        if j < 0:
            w, kw = cq_min(ck, rec, heap, bhead, qi, qf)
            if w != -1 - j or kw != tape_k[e]:
                bad += 1
            if count_ties:
                hs = qi[Q_HS]
                if (hs > 1 and ck[heap[1]] == kw) or (hs > 2 and ck[heap[2]] == kw):
                    ties += 1
        else:
            cq_update(j, tape_k[e], ck, rec, heap, bhead, qi, qf)
    return bad, ties


def time_replay(tape: dict, n: int, width: float | None, tries: int = 3) -> dict:
    """CPU s of a replay of ``tape`` on the tree (``width`` None) or on a calendar of that bucket
    width: the least of ``tries`` replays in a row (on a shared machine the others only add load)."""
    runs = [_replay_once(tape, n, width) for _ in range(tries)]
    return min(runs, key=lambda r: r["cpu_s"])


def _replay_once(tape: dict, n: int, width: float | None) -> dict:
    ti, tk = tape["tape_i"], tape["tape_k"]
    if width is None:
        m = 1 << max(0, (n - 1).bit_length())
        tree, key = np.zeros(2 * m, dtype=np.int64), np.zeros(2 * m)
        key[m:m + n] = tape["keys0"]
        core.tree_build(tree, key, n, m)
        c0 = time.process_time()
        bad = replay_tree(ti, tk, tree, key, m)
        cpu = time.process_time() - c0
        return {"cpu_s": cpu, "bad": int(bad)}
    q = new_queue(n)
    cq_build(tape["keys0"], tape["t0"], width, *queue_args(q))
    c0 = time.process_time()
    bad, _ = replay_calendar(ti, tk, False, *queue_args(q))
    cpu = time.process_time() - c0
    return {"cpu_s": cpu, "bad": int(bad), "rescans": int(q["qi"][Q_RESCANS]), "jumps": int(q["qi"][Q_JUMPS])}


def replay_size(tape: dict, n: int, interval: float, repeat: int) -> dict:
    """ns per update of the tree and of the calendar at each of WIDTHS, ``repeat`` interleaved rounds
    (order alternating); ties at the root counted once."""
    updates = int(np.count_nonzero(tape["tape_i"] >= 0))
    pops = len(tape["tape_i"]) - updates
    q = new_queue(n)
    cq_build(tape["keys0"], tape["t0"], interval, *queue_args(q))
    _, ties = replay_calendar(tape["tape_i"], tape["tape_k"], True, *queue_args(q))
    _replay_once({k: v[:3] if k.startswith("tape") else v for k, v in tape.items()}, n, None)  # compile
    names = ["tree"] + [f"calendar {w:g}" for w in WIDTHS]
    rounds = []
    for r in range(repeat):
        order = names if r % 2 == 0 else names[::-1]
        row = {}
        for name in order:
            res = time_replay(tape, n, None if name == "tree" else float(name.split()[1]) * interval)
            res["ns_per_update"] = 1e9 * res["cpu_s"] / updates
            row[name] = res
        rounds.append(row)
    med = {name: statistics.median(r[name]["ns_per_update"] for r in rounds) for name in names}
    best = min(WIDTHS, key=lambda w: med[f"calendar {w:g}"])
    return {"updates": updates, "pops": pops, "root_ties": int(ties),
            "roots_differing": max(r[name]["bad"] for r in rounds for name in names),
            "ns_per_update": med, "best_width": best, "rounds": rounds}


def _segment(sim, target: int, q: dict | None) -> dict:
    """``target`` more collisions in slices of unit time; CPU s and collisions."""
    c0 = sim.counters()["collisions"]
    t, cpu = sim.time, 0.0
    while sim.counters()["collisions"] - c0 < target:
        t = math.floor(t) + 1.0
        start = time.process_time()
        run_to(sim, t, q)
        cpu += time.process_time() - start
    coll = sim.counters()["collisions"] - c0
    return {"collisions": coll, "cpu_s": cpu, "collisions_per_cpu_s": coll / cpu}


def kernel_size(sim, target: int, width_scale: float, repeat: int) -> dict:
    """Tree and calendar kernels in turn on one gas, ``repeat`` rounds, order alternating; each
    kernel's queue rebuilt from the pending events before its segment (outside the timing)."""
    interval = event_interval(sim)
    rounds = []
    for r in range(repeat):
        row = {}
        for which in (("tree", "calendar") if r % 2 == 0 else ("calendar", "tree")):
            if which == "tree":
                rebuild_tree(sim)
                row["tree"] = _segment(sim, target, None)
            else:
                q = calendar_for(sim, width_scale, interval)
                row["calendar"] = _segment(sim, target, q)
        row["ratio"] = row["calendar"]["collisions_per_cpu_s"] / row["tree"]["collisions_per_cpu_s"]
        rounds.append(row)
    rebuild_tree(sim)
    ratios = [r["ratio"] for r in rounds]
    return {"collisions_per_segment": target, "width_scale": width_scale, "event_interval": interval,
            "tree_collisions_per_cpu_s": statistics.median(r["tree"]["collisions_per_cpu_s"] for r in rounds),
            "calendar_collisions_per_cpu_s": statistics.median(r["calendar"]["collisions_per_cpu_s"]
                                                               for r in rounds),
            "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios),
            "rounds": rounds}


def measure_size(n: int, repeat: int, min_collisions: int, tape_events: int, warmup_per_disk: float = 20.0) -> dict:
    sim = new_simulation(bench_scene(n, restitution=1.0, kind="specular"))
    _segment(sim, int(warmup_per_disk * n), None)
    interval = event_interval(sim)
    tape = make_tape(sim, int(2.5 * tape_events))
    replay = replay_size(tape, n, interval, repeat)
    del tape
    _segment(sim, 1000, calendar_for(sim, 1.0, interval))  # compile (or load) outside the timing
    kern = kernel_size(sim, max(30 * n, min_collisions), replay["best_width"], repeat)
    return {"n": n, "warmup_per_disk": warmup_per_disk, "replay": replay, "kernel": kern}


def verdict(report: dict) -> str:
    """The calendar's ratio at each N, and whether core.py should switch."""
    res = [(n, report["sizes_results"][str(n)]["kernel"]) for n in report["sizes"]]
    parts = ", ".join(f"{k['ratio_median']:.2f}x the tree at N = {n:,} (rounds {k['ratio_min']:.2f}-"
                      f"{k['ratio_max']:.2f})" for n, k in res)
    wins = [n for n, k in res if k["ratio_median"] >= WIN and k["ratio_min"] > 1.0]
    if wins:
        return (f"the calendar queue is {parts}, so core.py should switch to the calendar queue "
                f"(it wins by >= {100 * (WIN - 1):.0f}% at N = {', '.join(f'{n:,}' for n in wins)})")
    return f"the calendar queue is {parts}, so core.py keeps the tournament tree"


def markdown(report: dict) -> str:
    mb, ma = report["machine_before"], report["machine_after"]
    sizes = report["sizes"]
    rows = [report["sizes_results"][str(n)] for n in sizes]
    head = "| | " + " | ".join(f"N = {n:,}" for n in sizes) + " |"
    rule = "| --- |" + " --- |" * len(sizes)
    checks = report["checks"]
    lines = ["# The event queue: tournament tree or calendar queue", "",
             f"Elastic gas at area fraction {report['area_fraction']} (r = 1, specular walls, flights on, as the "
             f"peer benchmark runs it), after {rows[0]['warmup_per_disk']:g} collisions per disk. The calendar "
             "queue is Paul's (J. Comput. Phys. 221, 615 (2007)): N buckets (rounded up to a power of 2) of "
             "a width in mean intervals between events, the current bucket's disks in a binary heap, "
             "the rest in doubly linked lists, the disks beyond the window in an overflow list re-bucketed "
             "when the window moves on; ties go to the smaller disk index, as in the tree. "
             f"{report['repeat']} rounds, interleaved, order alternating; medians. Machine: {mb['platform']}, "
             f"{mb['cpus']} CPUs, load average before {mb['load_average']}, after {ma['load_average']}.", "",
             "## Same trajectory", "",
             "The calendar kernel (core.advance with the queue in place of the tree) against core.advance, "
             "every kernel array compared bit for bit (the tree rebuilt from the pending events):", ""]
    for c in checks:
        lines.append(f"- N = {c['n']}, r = {c['restitution']:g}, {c['heated_wall']} heated wall, "
                     f"{c['events']:,} events: {'identical' if c['same'] else 'DIFFERENT: ' + ', '.join(c['differ'])}")
    lines += ["", "## The kernels", "", head, rule]
    lines.append("| tree kernel (core.advance), collisions / CPU s | " + " | ".join(
        f"{r['kernel']['tree_collisions_per_cpu_s']:,.0f}" for r in rows) + " |")
    lines.append("| calendar kernel, collisions / CPU s | " + " | ".join(
        f"{r['kernel']['calendar_collisions_per_cpu_s']:,.0f}" for r in rows) + " |")
    lines.append("| calendar over tree, median (rounds' range) | " + " | ".join(
        f"{r['kernel']['ratio_median']:.3f} ({r['kernel']['ratio_min']:.3f}-{r['kernel']['ratio_max']:.3f})"
        for r in rows) + " |")
    lines.append("| bucket width used, mean event intervals | " + " | ".join(
        f"{r['kernel']['width_scale']:g}" for r in rows) + " |")
    lines.append("| collisions per segment | " + " | ".join(
        f"{r['kernel']['collisions_per_segment']:,}" for r in rows) + " |")
    lines += ["", "## The queues alone: one recorded key sequence replayed", "",
              "The tree kernel's own sequence of roots read and updates made, recorded event by event and "
              "replayed on each queue; ns per update (the root reads included), CPU time.", "", head, rule]
    for name in ["tree"] + [f"calendar {w:g}" for w in WIDTHS]:
        label = "tournament tree" if name == "tree" else f"calendar, buckets {name.split()[1]} intervals wide"
        lines.append(f"| {label} | " + " | ".join(f"{r['replay']['ns_per_update'][name]:.1f}" for r in rows) + " |")
    lines.append("| updates replayed | " + " | ".join(f"{r['replay']['updates']:,}" for r in rows) + " |")
    lines.append("| roots a replay read differently from the tape | " + " | ".join(
        f"{r['replay']['roots_differing']}" for r in rows) + " |")
    lines.append("| roots whose key another disk shares (of the roots read) | " + " | ".join(
        f"{r['replay']['root_ties']:,} of {r['replay']['pops']:,}" for r in rows) + " |")
    lines += ["", f"A switch needs the calendar kernel {WIN:.2f}x the tree or more (median) with every round above 1.",
              "", "## Verdict", "", report["verdict"][0].upper() + report["verdict"][1:] + "."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/event_queue.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=_sizes, default=[1000, 10_000, 100_000], help="comma-separated sizes")
    parser.add_argument("--repeat", type=int, default=3, help="rounds at each N")
    parser.add_argument("--min-collisions", type=int, default=1_000_000,
                        help="collisions per kernel segment at least (30 per disk otherwise)")
    parser.add_argument("--tape-events", type=int, default=1_000_000, help="events of the replayed sequence")
    parser.add_argument("--check-events", type=int, default=20_000, help="events of each bit-for-bit check")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="written as OUT.json and OUT.md")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if min(args.repeat, args.min_collisions, args.tape_events, args.check_events) < 1:
        print("--repeat, --min-collisions, --tape-events and --check-events: integers >= 1", file=sys.stderr)
        return 2
    report = {"area_fraction": 0.3, "sizes": args.n, "repeat": args.repeat, "machine_before": machine(),
              "widths": list(WIDTHS), "win": WIN,
              "checks": [same_as_core(n, r, kind, args.check_events) for n, r, kind in CHECKS],
              "sizes_results": {}}
    for c in report["checks"]:
        print(f"check N={c['n']} r={c['restitution']:g} {c['heated_wall']}: {c['events']:,} events, "
              f"{'identical' if c['same'] else 'DIFFERENT ' + str(c['differ'])}", flush=True)
    for n in args.n:
        r = measure_size(n, args.repeat, args.min_collisions, args.tape_events)
        report["sizes_results"][str(n)] = r
        k, rp = r["kernel"], r["replay"]
        print(f"N={n}: tree {k['tree_collisions_per_cpu_s']:,.0f} collisions/CPU s, calendar "
              f"{k['calendar_collisions_per_cpu_s']:,.0f}, ratio {k['ratio_median']:.3f} "
              f"({k['ratio_min']:.3f}-{k['ratio_max']:.3f}); replay ns/update: "
              + ", ".join(f"{name} {v:.1f}" for name, v in rp["ns_per_update"].items()), flush=True)
    report["machine_after"] = machine()
    report["python"] = platform.python_version()
    report["verdict"] = verdict(report)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    json_path, md_path = args.out.with_suffix(".json"), args.out.with_suffix(".md")
    write_json(json_path, report)
    write_text(md_path, markdown(report))
    print(report["verdict"])
    print(f"wrote {json_path} and {md_path}")
    return 0 if all(c["same"] for c in report["checks"]) else 3


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main())
