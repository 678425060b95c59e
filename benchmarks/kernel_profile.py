"""Where the exact kernel's time goes: its event loop timed phase by phase with the CPU's cycle counter.

``python benchmarks/kernel_profile.py [--n 1000,10000,100000] [--repeat 3]`` from the checkout's
root: the elastic gas of the peer benchmark (area fraction 0.3, r = 1, specular walls, flights
on), the shares of the loop's time in each phase, events per collision by kind, and the
uninstrumented rate beside it, interleaved; results to ``--out`` (.json and .md, each written
to a temporary file and renamed).  The instrumented loop is a copy of core.advance with
``llvm.readcyclecounter`` reads around each phase; it must leave the state bit for bit as
core.advance does (checked on every run), and each read's own cost is measured and taken off.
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
from llvmlite import ir  # noqa: E402
from numba.core import cgutils, types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

from benchmarks.peer_edmd import _sizes  # noqa: E402
from benchmarks.reference_rates import bench_scene, machine, new_simulation  # noqa: E402
from granlmp.paths import write_text  # noqa: E402
from granlmp.rundir import write_json  # noqa: E402
from reference_sim import core  # noqa: E402
from reference_sim.core import (A_DISSIPATED, A_TIME, A_WD_T0, C_COLLISIONS, C_CROSSINGS,  # noqa: E402
                                C_EVENTS, C_FLIGHTS, C_RNG, C_STALE, C_TC, C_WD_STREAK, DONE,
                                FLUSH_FLIGHTS, MAX_EVENTS, NEED_RANDOM, NO_PARTNER, P_FLIGHTS_FROM,
                                P_RESTITUTION, P_STRESS_BIN, P_TC, P_TOL, P_WD_WINDOW, I_NX, I_NY,
                                I_TREE, I_WD_EVENTS, RANDOMS_PER_EVENT, add_stress, cell_insert,
                                cell_remove, end_flight, predict_crossing, scan_cells, tree_update)
from reference_sim.simulation import _KERNEL_ORDER  # noqa: E402

DEFAULT_OUT = Path("benchmarks/results/kernel_profile")
jit = numba.njit(cache=True, _nrt=False)

#: the phases, in the order of the profile array (cycles in prof[k], times timed in prof[N_PH + k])
PHASES = ("select", "cross_move", "cross_strip", "cross_next", "tree", "collide", "flights",
          "pred_scan", "pred_rest", "wall")
(PH_SELECT, PH_CROSS_MOVE, PH_CROSS_STRIP, PH_CROSS_NEXT, PH_TREE, PH_COLLIDE, PH_FLIGHTS,
 PH_PRED_SCAN, PH_PRED_REST, PH_WALL) = range(len(PHASES))
N_PH = len(PHASES)
PH_TOTAL = 2 * N_PH  # cycles of the whole call
PROF_SIZE = 2 * N_PH + 1
#: what each phase is, for the report
PHASE_TEXT = {
    "select": "take the winner, the loop's checks and the watchdog, bring the disk to its time",
    "cross_move": "cell crossing: unlink from the old cell's list, link into the new one",
    "cross_strip": "cell crossing: pair search over the newly adjacent strip of three cells",
    "cross_next": "cell crossing: the next crossing time and the slot update",
    "tree": "tournament tree updates (one per predicted disk)",
    "collide": "disk-disk collision arithmetic, collision counters and the stress tally",
    "flights": "flight records (end_flight: close and open a free flight)",
    "pred_scan": "predict: pair search over the 3 x 3 cells (after collisions, wall hits, stale events)",
    "pred_rest": "predict: wall times and the next cell crossing",
    "wall": "wall hit arithmetic",
}
#: what the peer's source says (Graphical-EDMD, src/EDMD.c and EDMD.h at the commit built)
PEER_NOTES = [
    "cells: `Nxcells = (int)(halfLx)` with disks of radius 1 (`p->rad = 1`), so cells at least one "
    "diameter wide, as ours (EDMD.c, cellListInit constants).",
    "cell crossings are events (`CELLCROSS`, `crossingEventNormal`), one pending crossing and one "
    "pending collision per disk (`eventList[i]` and `eventList[N + i]`), as ours.",
    "stale collisions are found by the partner's collision counter (`collActual` against `coll`), "
    "as ours.",
    "event queue: Paul's calendar of `paulListN = N` lists of width `dtPaul = PAUL_DT_SCALE / N` "
    "in front of a binary search tree holding only the current list's events (EDMD.c, "
    "addEventToQueue, addNextPaulEvent); ours is a complete tournament tree over the disks.",
    "state: one `struct particle` per disk (x, y, vx, vy, local time t, cell links and counters in "
    "one record); ours holds one array per field.",
]


@intrinsic
def rdtsc(typingctx):
    """The CPU's cycle counter (llvm.readcyclecounter: rdtsc on x86-64)."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(64), []),
                                            "llvm.readcyclecounter")
        return builder.call(fn, [])
    return sig, codegen


@jit
def read_cost(k):
    """Mean cycles between two back-to-back counter reads: what one timed phase adds by being timed."""
    s = 0
    for _ in range(k):
        a = rdtsc()
        b = rdtsc()
        s += b - a
    return s / k


@jit
def prof_predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t, cross_dir,
                 cx, cy, head, nxt, prm, iprm, prof, c0):
    """core.predict, timed from counter value c0: the 3 x 3 pair search apart from the walls and the
    next crossing; returns the counter at its end."""
    x = rx[i]
    y = ry[i]
    ux = vx[i]
    uy = vy[i]
    length = prm[core.P_LENGTH]
    width = prm[core.P_WIDTH]
    best = math.inf
    who = NO_PARTNER
    if ux < 0.0:
        dt = (0.5 - x) / ux
        best = t + (dt if dt > 0.0 else 0.0)
        who = -1 - core.WALL_HEATED
    elif ux > 0.0:
        dt = (length - 0.5 - x) / ux
        best = t + (dt if dt > 0.0 else 0.0)
        who = -1 - core.WALL_FAR
    if uy < 0.0:
        dt = (0.5 - y) / uy
        tw = t + (dt if dt > 0.0 else 0.0)
        if tw < best:
            best = tw
            who = -1 - core.WALL_BOTTOM
    elif uy > 0.0:
        dt = (width - 0.5 - y) / uy
        tw = t + (dt if dt > 0.0 else 0.0)
        if tw < best:
            best = tw
            who = -1 - core.WALL_TOP
    nx = iprm[I_NX]
    ny = iprm[I_NY]
    gx = cx[i]
    gy = cy[i]
    c1 = rdtsc()
    best, who = scan_cells(i, t, gx - 1 if gx > 0 else 0, gx + 2 if gx + 2 < nx else nx,
                           gy - 1 if gy > 0 else 0, gy + 2 if gy + 2 < ny else ny,
                           best, who, rx, ry, vx, vy, tloc, head, nxt, ny, prm[P_TOL])
    c2 = rdtsc()
    coll_t[i] = best
    partner[i] = who
    if who >= 0:
        pcount[i] = count[who]
    predict_crossing(i, t, rx, ry, vx, vy, cross_t, cross_dir, cx, cy, prm, iprm)
    c3 = rdtsc()
    prof[PH_PRED_SCAN] += c2 - c1
    prof[PH_PRED_REST] += (c1 - c0) + (c3 - c2)
    prof[N_PH + PH_PRED_SCAN] += 1
    prof[N_PH + PH_PRED_REST] += 2
    return c3


@jit
def _tree(i, key, tree, coll_t, cross_t, m, prof, c):
    key[m + i] = min(coll_t[i], cross_t[i])
    tree_update(tree, key, m, i)
    return _lap(prof, PH_TREE, c)


@jit
def _lap(prof, phase, c0):
    """Add the cycles since c0 to ``phase``; return the counter now."""
    c1 = rdtsc()
    prof[phase] += c1 - c0
    prof[N_PH + phase] += 1
    return c1


@jit
def prof_advance(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t, cross_dir,
                 key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t,
                 stress, urand, acc, cnt, prm, iprm, t_stop, max_events, prof):
    """core.advance with each phase timed into ``prof`` (no debug overlap checks)."""
    start = rdtsc()
    m = iprm[I_TREE]
    ny = iprm[I_NY]
    nx = iprm[I_NX]
    restitution = prm[P_RESTITUTION]
    tc = prm[P_TC]
    tol = prm[P_TOL]
    wd_window = prm[P_WD_WINDOW]
    wd_events = iprm[I_WD_EVENTS]
    n_urand = len(urand)
    n_buf = len(buf_x)
    done = 0
    code = MAX_EVENTS
    c = rdtsc()  # every read ends one phase and starts the next: no time between phases goes untimed
    while done < max_events:
        i = tree[1]
        t = key[1]
        if t > t_stop:
            code = DONE
            break
        if cnt[C_RNG] + RANDOMS_PER_EVENT > n_urand:
            code = NEED_RANDOM
            break
        if cnt[C_FLIGHTS] + 2 > n_buf:
            code = FLUSH_FLIGHTS
            break
        done += 1
        cnt[C_EVENTS] += 1
        acc[A_TIME] = t
        if t - acc[A_WD_T0] < wd_window:
            cnt[C_WD_STREAK] += 1
            if cnt[C_WD_STREAK] >= wd_events:
                code = core.WATCHDOG
                break
        else:
            acc[A_WD_T0] = t
            cnt[C_WD_STREAK] = 0
        rx[i] += vx[i] * (t - tloc[i])
        ry[i] += vy[i] * (t - tloc[i])
        tloc[i] = t
        p = partner[i]
        c = _lap(prof, PH_SELECT, c)
        if cross_t[i] <= coll_t[i]:
            cnt[C_CROSSINGS] += 1
            d = cross_dir[i]
            cell_remove(i, cx[i] * ny + cy[i], head, nxt, prv)
            if d == 0:
                cx[i] += 1
            elif d == 1:
                cx[i] -= 1
            elif d == 2:
                cy[i] += 1
            else:
                cy[i] -= 1
            gx = cx[i]
            gy = cy[i]
            cell_insert(i, gx * ny + gy, head, nxt, prv)
            if d == 0:
                x0, x1, y0, y1 = gx + 1, gx + 2, gy - 1, gy + 2
            elif d == 1:
                x0, x1, y0, y1 = gx - 1, gx, gy - 1, gy + 2
            elif d == 2:
                x0, x1, y0, y1 = gx - 1, gx + 2, gy + 1, gy + 2
            else:
                x0, x1, y0, y1 = gx - 1, gx + 2, gy - 1, gy
            c = _lap(prof, PH_CROSS_MOVE, c)
            best, who = scan_cells(i, t, max(x0, 0), min(x1, nx), max(y0, 0), min(y1, ny),
                                   coll_t[i], p, rx, ry, vx, vy, tloc, head, nxt, ny, tol)
            c = _lap(prof, PH_CROSS_STRIP, c)
            if who != p or best < coll_t[i]:
                coll_t[i] = best
                partner[i] = who
                if who >= 0:
                    pcount[i] = count[who]
            predict_crossing(i, t, rx, ry, vx, vy, cross_t, cross_dir, cx, cy, prm, iprm)
            c = _lap(prof, PH_CROSS_NEXT, c)
            c = _tree(i, key, tree, coll_t, cross_t, m, prof, c)
        elif p >= 0:
            if count[p] != pcount[i]:
                cnt[C_STALE] += 1
                c = prof_predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                                 cross_dir, cx, cy, head, nxt, prm, iprm, prof, c)
                c = _tree(i, key, tree, coll_t, cross_t, m, prof, c)
                continue
            rx[p] += vx[p] * (t - tloc[p])
            ry[p] += vy[p] * (t - tloc[p])
            tloc[p] = t
            dx = rx[i] - rx[p]
            dy = ry[i] - ry[p]
            inv = 1.0 / math.sqrt(dx * dx + dy * dy)
            ex = dx * inv
            ey = dy * inv
            g = (vx[i] - vx[p]) * ex + (vy[i] - vy[p]) * ey
            if g < 0.0:
                r_eff = restitution
                if t - last_coll[i] < tc or t - last_coll[p] < tc:
                    r_eff = 1.0
                    cnt[C_TC] += 1
                q = 0.5 * (1.0 + r_eff) * g
                vx[i] -= q * ex
                vy[i] -= q * ey
                vx[p] += q * ex
                vy[p] += q * ey
                acc[A_DISSIPATED] += 0.25 * (1.0 - r_eff * r_eff) * g * g
                if t >= prm[P_FLIGHTS_FROM]:
                    add_stress(rx[i], rx[p], abs(q * ex), stress, prm[P_STRESS_BIN])
            last_coll[i] = t
            last_coll[p] = t
            count[i] += 1
            count[p] += 1
            cnt[C_COLLISIONS] += 1
            c = _lap(prof, PH_COLLIDE, c)
            end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            end_flight(p, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            c = _lap(prof, PH_FLIGHTS, c)
            c = prof_predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                             cross_dir, cx, cy, head, nxt, prm, iprm, prof, c)
            c = prof_predict(p, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                             cross_dir, cx, cy, head, nxt, prm, iprm, prof, c)
            c = _tree(i, key, tree, coll_t, cross_t, m, prof, c)
            c = _tree(p, key, tree, coll_t, cross_t, m, prof, c)
        else:
            wall = -1 - p
            if wall == core.WALL_HEATED:
                rx[i] = 0.5
                e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                v_in = -vx[i]
                kind = iprm[core.I_WALL_KIND]
                thermal = kind == core.WALL_THERMAL
                if kind == core.WALL_MAXWELL:
                    thermal = urand[cnt[C_RNG]] < prm[core.P_ACCOMMODATION]
                    cnt[C_RNG] += 1
                if thermal:
                    core.emit_thermal(i, vx, vy, urand, cnt, prm[core.P_TWALL])
                else:
                    vx[i] = -vx[i]
                acc[core.A_MOM_HEATED] += v_in + vx[i]
                acc[core.A_INJECTED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                cnt[core.C_HEATED_HITS] += 1
            elif wall == core.WALL_FAR:
                rx[i] = prm[core.P_LENGTH] - 0.5
                if iprm[core.I_FAR_KIND] == core.FAR_THERMAL:
                    # the heated wall's law mirrored: re-emitted towards -x at the far wall's temperature
                    e_before = 0.5 * (vx[i] * vx[i] + vy[i] * vy[i])
                    v_in = vx[i]
                    core.emit_thermal(i, vx, vy, urand, cnt, prm[core.P_TFAR])
                    vx[i] = -vx[i]
                    acc[core.A_MOM_FAR] += v_in - vx[i]
                    if abs(ry[i] - 0.5 * prm[core.P_WIDTH]) < 0.25 * prm[core.P_WIDTH]:
                        acc[core.A_MOM_FAR_MID] += v_in - vx[i]
                    acc[core.A_FAR_EXCHANGED] += 0.5 * (vx[i] * vx[i] + vy[i] * vy[i]) - e_before
                else:
                    acc[core.A_MOM_FAR] += 2.0 * abs(vx[i])
                    if abs(ry[i] - 0.5 * prm[core.P_WIDTH]) < 0.25 * prm[core.P_WIDTH]:
                        acc[core.A_MOM_FAR_MID] += 2.0 * abs(vx[i])
                    vx[i] = -vx[i]
                cnt[core.C_FAR_HITS] += 1
            else:
                ry[i] = 0.5 if wall == core.WALL_BOTTOM else prm[core.P_WIDTH] - 0.5
                acc[core.A_MOM_SIDE] += 2.0 * abs(vy[i])
                if abs(rx[i] - 0.5 * prm[core.P_LENGTH]) < 0.25 * prm[core.P_LENGTH]:
                    acc[core.A_MOM_SIDE_MID] += 2.0 * abs(vy[i])
                vy[i] = -vy[i]
                cnt[core.C_SIDE_HITS] += 1
            count[i] += 1
            c = _lap(prof, PH_WALL, c)
            end_flight(i, t, rx, ry, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t, cnt, prm, iprm)
            c = _lap(prof, PH_FLIGHTS, c)
            c = prof_predict(i, t, rx, ry, vx, vy, tloc, count, coll_t, partner, pcount, cross_t,
                             cross_dir, cx, cy, head, nxt, prm, iprm, prof, c)
            c = _tree(i, key, tree, coll_t, cross_t, m, prof, c)
    prof[PH_TOTAL] += rdtsc() - start
    return code


@jit
def _lap_loop(k, prof):
    """Mean cycles one timed phase adds by being timed: a counter read and the two tallies of _lap."""
    c = rdtsc()
    for _ in range(k):
        c = _lap(prof, 0, c)
    return prof[0] / k


def lap_cost(k: int = 1_000_000) -> float:
    """Cycles one timed phase adds by being timed (the fastest of 5 loops of ``k`` laps)."""
    return min(_lap_loop(k, np.zeros(PROF_SIZE, dtype=np.int64)) for _ in range(5))


def _segment(sim, target: int, kernel=None) -> dict:
    """Advance ``sim`` by ``target`` more collisions with core.advance, or with ``kernel`` (the
    instrumented loop, its profile array appended); CPU and wall seconds and the counters' changes."""
    start = sim.counters()
    t, cpu, wall = sim.time, 0.0, 0.0
    prof = np.zeros(PROF_SIZE, dtype=np.int64)
    while sim.counters()["collisions"] - start["collisions"] < target:
        t += 1.0
        c0, w0 = time.process_time(), time.perf_counter()
        while True:
            code = (sim.advance(t, 10 ** 12) if kernel is None
                    else sim.call(kernel, float(t), 10 ** 12, prof))
            if code != FLUSH_FLIGHTS:
                break
            sim.take_flights()
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
    end = sim.counters()
    diff = {k: end[k] - start[k] for k in ("collisions", "events", "cell_crossings", "stale_events",
                                          "heated_wall_hits", "far_wall_hits", "side_wall_hits")}
    return {"counts": diff, "cpu_s": cpu, "wall_s": wall, "prof": prof}


def split(prof: np.ndarray, collisions: int, cost: float, ghz: float) -> dict:
    """The profile array as ns per collision and share of the loop's time by phase, ``cost`` cycles
    taken off each timed phase (the timing's own cost); ``other``: the call's entry and exit."""
    cyc = {name: float(prof[k]) - cost * float(prof[N_PH + k]) for k, name in enumerate(PHASES)}
    total = float(prof[PH_TOTAL]) - cost * float(prof[N_PH:2 * N_PH].sum())
    cyc["other"] = total - sum(cyc.values())
    return {"ns_per_collision": {k: v / ghz / collisions for k, v in cyc.items()},
            "total_ns_per_collision": total / ghz / collisions,
            "share": {k: v / total for k, v in cyc.items()}}


def read_cost_in_situ(plain_ns: float, profiled_ns: float, reads_per_collision: float, ghz: float,
                      ceiling: float) -> float:
    """Cycles one counter read costs inside the loop: the profiled loop's extra time per collision
    over the reads it makes, between 0 and ``ceiling`` (the back-to-back cost, which out-of-order
    execution hides in part inside the loop)."""
    extra = (profiled_ns - plain_ns) * ghz / reads_per_collision
    return min(max(extra, 0.0), ceiling)


def counter_ghz(seconds: float = 0.2) -> float:
    """Cycle-counter ticks per ns, against perf_counter."""
    c0, t0 = rdtsc_now(), time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pass
    return (rdtsc_now() - c0) / ((time.perf_counter() - t0) * 1e9)


@jit
def rdtsc_now():
    return rdtsc()


def events_split(counts: dict) -> dict:
    """Events per collision by kind: collisions (1), cell crossings, stale events, wall hits."""
    c = counts["collisions"]
    walls = counts["heated_wall_hits"] + counts["far_wall_hits"] + counts["side_wall_hits"]
    return {"events": counts["events"] / c, "crossings": counts["cell_crossings"] / c,
            "stale": counts["stale_events"] / c, "walls": walls / c}


def profile_size(n: int, repeat: int, min_collisions: int, warmup_per_disk: float = 20.0) -> dict:
    """At N = n: ``repeat`` pairs of segments on one elastic gas (plain and profiled, the order
    alternating), after ``warmup_per_disk`` collisions per disk; the medians and every segment."""
    sim = new_simulation(bench_scene(n, restitution=1.0, kind="specular"))
    _segment(sim, int(warmup_per_disk * n))
    target = max(30 * n, min_collisions)
    ceiling, ghz = lap_cost(), counter_ghz()
    _segment(sim, 1000, prof_advance)  # compile (or load) the instrumented loop outside the timing
    segs = []
    for r in range(repeat):
        seg = {}
        for which in (("plain", "profiled") if r % 2 == 0 else ("profiled", "plain")):
            seg[which] = _segment(sim, target, None if which == "plain" else prof_advance)
        segs.append(seg)
    plain_ns = statistics.median(1e9 * s["plain"]["cpu_s"] / s["plain"]["counts"]["collisions"] for s in segs)
    prof_ns = statistics.median(1e9 * s["profiled"]["cpu_s"] / s["profiled"]["counts"]["collisions"]
                                for s in segs)
    reads = statistics.median(s["profiled"]["prof"][N_PH:2 * N_PH].sum() / s["profiled"]["counts"]["collisions"]
                              for s in segs)
    cost = read_cost_in_situ(plain_ns, prof_ns, reads, ghz, ceiling)
    rows = []
    for seg in segs:
        pl, pr = seg["plain"], seg["profiled"]
        rows.append({"plain_collisions_per_cpu_s": pl["counts"]["collisions"] / pl["cpu_s"],
                     "profiled_collisions_per_cpu_s": pr["counts"]["collisions"] / pr["cpu_s"],
                     "events_per_collision": events_split(pl["counts"]),
                     **split(pr["prof"], pr["counts"]["collisions"], cost, ghz)})
    med = {"plain_collisions_per_cpu_s": statistics.median(r["plain_collisions_per_cpu_s"] for r in rows),
           "profiled_collisions_per_cpu_s": statistics.median(r["profiled_collisions_per_cpu_s"] for r in rows),
           "total_ns_per_collision": statistics.median(r["total_ns_per_collision"] for r in rows)}
    for key in ("ns_per_collision", "share"):
        med[key] = {k: statistics.median(r[key][k] for r in rows) for k in rows[0][key]}
    med["events_per_collision"] = {k: statistics.median(r["events_per_collision"][k] for r in rows)
                                   for k in rows[0]["events_per_collision"]}
    med["plain_ns_per_collision"] = 1e9 / med["plain_collisions_per_cpu_s"]
    return {"n": n, "collisions_per_segment": target, "read_cost_cycles": cost,
            "back_to_back_read_cycles": ceiling, "reads_per_collision": reads, "counter_ghz": ghz,
            "median": med, "rounds": rows}


def same_as_core(n: int = 200, events: int = 20_000) -> bool:
    """The instrumented loop leaves every kernel array bit for bit as core.advance does (``events``
    events of the elastic gas of N = n, flights on)."""
    scene = bench_scene(n, restitution=1.0, kind="specular")
    a, b = new_simulation(scene), new_simulation(scene)
    a.advance(math.inf, events)
    b.call(prof_advance, math.inf, events, np.zeros(PROF_SIZE, dtype=np.int64))
    sa, sb = a.kernel_arrays(), b.kernel_arrays()
    return all(np.array_equal(np.asarray(sa[k]), np.asarray(sb[k])) for k in _KERNEL_ORDER)


def markdown(report: dict) -> str:
    """The report's tables: shares and ns per collision by phase, events per collision, the peer."""
    mb, ma = report["machine_before"], report["machine_after"]
    sizes = report["sizes"]
    lines = ["# Where the exact kernel's time goes", "",
             f"Elastic gas at area fraction {report['area_fraction']} (r = 1, specular walls, flights on, as "
             f"the peer benchmark runs it), after {report['warmup_per_disk']:g} collisions per disk; "
             f"{report['repeat']} rounds at each N, each a segment of the plain kernel (core.advance) and one "
             "of the instrumented copy, interleaved, order alternating; medians. "
             f"Machine: {mb['platform']}, {mb['cpus']} CPUs, load average before {mb['load_average']}, "
             f"after {ma['load_average']}.", "",
             f"The instrumented copy leaves the state bit for bit as core.advance does: "
             f"{'checked' if report['same_as_core'] else 'FAILED'} on N = {report['check_n']}, "
             f"{report['check_events']:,} events.", ""]
    head = "| | " + " | ".join(f"N = {n:,}" for n in sizes) + " |"
    rule = "| --- |" + " --- |" * len(sizes)
    rows = [report["sizes_results"][str(n)] for n in sizes]
    lines += ["## Rates", "", head, rule]
    lines.append("| plain kernel, collisions / CPU s | " + " | ".join(
        f"{r['median']['plain_collisions_per_cpu_s']:,.0f}" for r in rows) + " |")
    lines.append("| plain kernel, ns per collision | " + " | ".join(
        f"{r['median']['plain_ns_per_collision']:.0f}" for r in rows) + " |")
    lines.append("| instrumented, ns per collision, timing cost taken off | " + " | ".join(
        f"{r['median']['total_ns_per_collision']:.0f}" for r in rows) + " |")
    lines.append("| counter reads per collision | " + " | ".join(
        f"{r['reads_per_collision']:.1f}" for r in rows) + " |")
    lines.append("| cycles one read costs in the loop (back to back) | " + " | ".join(
        f"{r['read_cost_cycles']:.1f} ({r['back_to_back_read_cycles']:.1f})" for r in rows) + " |")
    lines += ["", "## Share of the loop's time, and ns per collision, by phase", "",
              "| phase | what | " + " | ".join(f"N = {n:,}" for n in sizes) + " |",
              "| --- | --- |" + " --- |" * len(sizes)]
    for ph in (*PHASES, "other"):
        cells = [f"{100 * r['median']['share'][ph]:.1f}% ({r['median']['ns_per_collision'][ph]:.0f} ns)"
                 for r in rows]
        lines.append(f"| {ph} | {PHASE_TEXT.get(ph, 'entry and exit of the kernel call')} | " + " | ".join(cells) + " |")
    lines += ["", "## Events per collision", "", head, rule]
    for kind, text in (("events", "all events"), ("crossings", "cell crossings"), ("stale", "stale events"),
                       ("walls", "wall hits")):
        lines.append(f"| {text} | " + " | ".join(f"{r['median']['events_per_collision'][kind]:.3f}" for r in rows) + " |")
    lines += ["", "Each event is one collision, cell crossing, stale event or wall hit, so all events = 1 + "
              "crossings + stale + walls.", "",
              "The phases' split is as exact as the cycle counter's placement: its reads do not wait for the "
              "loads before them, so a cache miss can be counted in the phase after the one that issued it; "
              "the total is checked against the plain kernel's rate (the first table).", "",
              "## The peer (Graphical-EDMD), from its source", ""]
    lines += [f"- {note}" for note in PEER_NOTES]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/kernel_profile.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=_sizes, default=[1000, 10_000, 100_000], help="comma-separated sizes")
    parser.add_argument("--repeat", type=int, default=3, help="rounds at each N (plain and instrumented)")
    parser.add_argument("--min-collisions", type=int, default=1_000_000,
                        help="collisions per segment at least (30 per disk otherwise)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="written as OUT.json and OUT.md")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.repeat < 1 or args.min_collisions < 1:
        print("--repeat and --min-collisions: integers >= 1", file=sys.stderr)
        return 2
    check_n, check_events = 200, 20_000
    report = {"area_fraction": 0.3, "sizes": args.n, "repeat": args.repeat, "warmup_per_disk": 20.0,
              "machine_before": machine(), "check_n": check_n, "check_events": check_events,
              "same_as_core": same_as_core(check_n, check_events), "peer_notes": PEER_NOTES,
              "phases": PHASE_TEXT, "sizes_results": {}}
    for n in args.n:
        r = profile_size(n, args.repeat, args.min_collisions)
        report["sizes_results"][str(n)] = r
        m = r["median"]
        top = sorted(m["share"].items(), key=lambda kv: -kv[1])[:3]
        print(f"N={n}: plain {m['plain_collisions_per_cpu_s']:,.0f} collisions/CPU s "
              f"({m['plain_ns_per_collision']:.0f} ns each); largest shares "
              + ", ".join(f"{k} {100 * v:.0f}%" for k, v in top), flush=True)
    report["machine_after"] = machine()
    report["python"] = platform.python_version()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    json_path, md_path = args.out.with_suffix(".json"), args.out.with_suffix(".md")
    write_json(json_path, report)
    write_text(md_path, markdown(report))
    print(f"wrote {json_path} and {md_path}")
    return 0 if report["same_as_core"] else 3


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main())
