"""The reference benchmark's memory scan: the cost per collision against the state's size.

``python benchmarks/reference.py --memory-scan`` measures the cost per collision of the
elastic gas against the size of the state the kernels read at random, beside the latency
of a dependent load over that many bytes and the times of the engine's own tree update and
pair search on that state (docs/reference_engine.md, "Speed"); its table, and the plot
beside it.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path

import numba
import numpy as np

from benchmarks.reference_rates import _run_collisions, bench_scene, machine, new_simulation
from reference_sim import core


@functools.lru_cache(maxsize=None)
def _chase_kernel():
    """The compiled pointer chase, built once per process."""

    @numba.njit(cache=True)
    def chase(nxt, steps):
        """Follow the cycle nxt for ``steps`` loads, each address depending on the last."""
        j = 0
        for _ in range(steps):
            j = nxt[j]
        return j
    return chase


def chase_cycle(lines: int, seed: int = 1) -> np.ndarray:
    """One random cycle through ``lines`` cache lines: nxt[8 a] = 8 b, a -> b, one int64 per line."""
    stride = 8
    order = np.random.default_rng(seed).permutation(lines)
    nxt = np.zeros(lines * stride, dtype=np.int64)
    nxt[order * stride] = np.roll(order, -1) * stride
    return nxt


def load_latency(nbytes: int, steps: int = 4_000_000, seed: int = 1) -> float:
    """Time per dependent load [ns] over a random cyclic permutation of ``nbytes``.

    One int64 per 64-byte cache line, so every load touches a new line: the latency
    of the memory level that holds ``nbytes``, which is what a pair search pays when
    it follows cell head -> disk -> next disk through a state of that size.
    """
    nxt = chase_cycle(max(2, nbytes // 64), seed)
    chase = _chase_kernel()
    chase(nxt, 1000)
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        chase(nxt, steps)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e9


@functools.lru_cache(maxsize=None)
def _kernel_probes():
    """Compiled loops over the engine's own tree update and pair search, built once per process."""


    @numba.njit(cache=True, _nrt=False)
    def reinsert(tree, key, m, delays):
        """Take the winner and put it back later by each delay, as every event does."""
        for q in range(len(delays)):
            i = tree[1]
            key[m + i] = key[1] + delays[q]
            core.tree_update(tree, key, m, i)
        return tree[1]

    @numba.njit(cache=True, _nrt=False)
    def search(disks, t, rx, ry, vx, vy, tloc, cx, cy, head, nxt, nx, ny, tol):
        """The 3 x 3 pair search of ``predict`` for each disk in turn (independent searches)."""
        found = 0
        for q in range(len(disks)):
            i = disks[q]
            gx = cx[i]
            gy = cy[i]
            best, who = core.scan_cells(i, t, max(gx - 1, 0), min(gx + 2, nx), max(gy - 1, 0),
                                        min(gy + 2, ny), math.inf, core.NO_PARTNER, rx, ry, vx, vy,
                                        tloc, head, nxt, ny, tol)
            found += who >= 0
        return found
    return reinsert, search


def kernel_costs(sim, probes: int = 1_000_000, seed: int = 1) -> dict:
    """Time [ns] of one tree update of the winner and one 3 x 3 pair search, on a copy of sim's state.

    The tree: the winner is taken and put back later by the delay of a pending event
    drawn from the tree's own keys, probes times over, each update starting from the
    tree the last one left (as consecutive events do).  The search: the pair search of
    a disk drawn at random, probes times over; the searches do not wait one for another,
    so this is the cheapest a search can be at that size.
    """

    reinsert, search = _kernel_probes()
    st = sim._state
    rng = np.random.default_rng(seed)
    n, m = sim.n, int(st["iprm"][core.I_TREE])
    tree, key = np.array(st["tree"]), np.array(st["key"])
    pending = key[m:m + n]
    delays = np.maximum(rng.choice(pending, probes) - key[1], 0.0)
    disks = rng.integers(0, n, probes)
    args = [np.asarray(st[k]) for k in ("rx", "ry", "vx", "vy", "tloc", "cx", "cy", "head", "nxt")]
    nx, ny = sim.grid
    tol = float(st["prm"][core.P_TOL])
    t = float(np.max(args[4]))
    reinsert(tree.copy(), key.copy(), m, delays[:1000])
    search(disks[:1000], t, *args, nx, ny, tol)
    t0 = time.perf_counter()
    reinsert(tree, key, m, delays)
    t1 = time.perf_counter()
    search(disks, t, *args, nx, ny, tol)
    t2 = time.perf_counter()
    return {"tree_update_ns": (t1 - t0) / probes * 1e9, "pair_search_ns": (t2 - t1) / probes * 1e9}


def cache_sizes() -> dict:
    """Data and unified cache sizes of CPU 0 [bytes] by level, from sysfs (empty if unknown)."""
    out = {}
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            kind = (index / "type").read_text().strip()
            level = int((index / "level").read_text())
            size = (index / "size").read_text().strip()
        except (OSError, ValueError):
            continue
        if kind == "Instruction":
            continue
        scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(size[-1], 1)
        out[f"L{level}"] = int(size.rstrip("KMG")) * scale
    return out


def memory_scan(args) -> dict:
    """Cost per collision against the size of the state, beside the latency of a load at that size.

    The elastic equilibrium gas (r = 1, specular walls) of the scaling benchmark, whose
    state is the same at every N, at each of ``--memory-sizes``; for each, the bytes the
    kernels read at random (disks, cells, tree) and the measured latency of a dependent
    load over that many bytes.  Each rate is the fastest of ``--repeat`` measurements.
    """

    report = {"machine_before": machine(), "caches": cache_sizes(), "memory": {}}
    for n in args.memory_sizes:
        scene = bench_scene(n, restitution=1.0, kind="specular")
        sim = new_simulation(scene)
        grow, fixed = sim.state_bytes()
        _run_collisions(sim, 20 * n)
        # the fastest of --repeat measurements: the machine's other load only ever slows a run
        r = max((_run_collisions(sim, max(20 * n, args.memory_collisions)) for _ in range(args.repeat)),
                key=lambda x: x["collisions_per_cpu_s"])
        row = {"state_bytes": grow, "bytes_per_disk": grow / n, "fixed_buffer_bytes": fixed,
               "collisions_per_cpu_s": r["collisions_per_cpu_s"],
               "ns_per_collision": 1e9 / r["collisions_per_cpu_s"],
               "events_per_collision": r["events"] / r["collisions"],
               "load_latency_ns": load_latency(grow)}
        row.update(kernel_costs(sim))
        report["memory"][str(n)] = row
        print(f"N={n}: state {grow / 2**20:.2f} MiB ({row['bytes_per_disk']:.0f} B per disk), "
              f"{row['collisions_per_cpu_s'] / 1e6:.3f} M collisions per CPU s "
              f"({row['ns_per_collision']:.0f} ns each), dependent load over the state "
              f"{row['load_latency_ns']:.1f} ns; tree update {row['tree_update_ns']:.0f} ns, "
              f"pair search {row['pair_search_ns']:.0f} ns", flush=True)
    lat = np.array([r["load_latency_ns"] for r in report["memory"].values()])
    cost = np.array([r["ns_per_collision"] for r in report["memory"].values()])
    if len(lat) >= 2:
        # cost = compute + (loads that wait one after the other) x latency
        slope, intercept = np.polyfit(lat, cost, 1)
        report["fit"] = {"ns_per_collision_at_zero_latency": float(intercept),
                         "serial_loads_per_collision": float(slope)}
        print(f"ns per collision = {intercept:.0f} + {slope:.1f} x latency: about {slope:.0f} loads per "
              "collision wait for one another", flush=True)
    report["machine_after"] = machine()
    return report


def _size(nbytes: float) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:g} {unit}"
    return f"{nbytes:g} B"


def plot_memory(report: dict, path: Path) -> None:
    """Collisions per CPU second and load latency against the state size, caches marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(report["memory"].items())
    size = np.array([r["state_bytes"] for _, r in rows]) / 2**20
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(size, [r["collisions_per_cpu_s"] / 1e6 for _, r in rows], "o-", color="C0")
    for (n, r), s_mb in zip(rows, size):
        ax.annotate(f"N={int(n):,}", (s_mb, r["collisions_per_cpu_s"] / 1e6), textcoords="offset points",
                    xytext=(4, 6), fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("state read at random by the kernels [MiB]")
    ax.set_ylabel("M collisions per CPU second", color="C0")
    ax2 = ax.twinx()
    ax2.plot(size, [r["load_latency_ns"] for _, r in rows], "s--", color="C3")
    ax2.set_ylabel("dependent load over that state [ns]", color="C3")
    for level, nbytes in report.get("caches", {}).items():
        if nbytes / 2**20 <= size.max() * 2:
            ax.axvline(nbytes / 2**20, color="0.6", lw=0.8)
            ax.text(nbytes / 2**20, ax.get_ylim()[1], f" {level}", va="top", fontsize=8, color="0.4")
    ax.set_title("elastic gas, area fraction 0.3: cost per collision follows the memory level", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)



def markdown_memory(report: dict) -> list[str]:
    """The table of :func:`memory_scan`, its least-squares line and what the last columns time."""
    caches = ", ".join(f"{k} {_size(v)}" for k, v in report.get("caches", {}).items())
    lines = [f"Caches of one core (sysfs): {caches or 'unknown'}.", "",
             "| N | state read at random | bytes per disk | collisions / CPU s | ns per collision | "
             "events per collision | dependent load over the state | tree update of the winner | "
             "3 x 3 pair search |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in report["memory"].items():
        lines.append(f"| {int(n):,} | {r['state_bytes'] / 2**20:.2f} MiB | {r['bytes_per_disk']:.0f} | "
                     f"{r['collisions_per_cpu_s']:,.0f} | {r['ns_per_collision']:.0f} | "
                     f"{r['events_per_collision']:.2f} | {r['load_latency_ns']:.1f} ns | "
                     f"{r.get('tree_update_ns', math.nan):.0f} ns | {r.get('pair_search_ns', math.nan):.0f} ns |")
    if "fit" in report:
        f = report["fit"]
        lines += ["", f"Least-squares line through the rows: ns per collision = "
                      f"{f['ns_per_collision_at_zero_latency']:.0f} + {f['serial_loads_per_collision']:.1f} "
                      "x (load latency): about that many loads per collision wait for one another."]
    lines += ["", "The last two columns time the engine's own kernels on the state of that run: the "
                  "winner of the tournament tree taken and put back later, each update starting from the "
                  "tree the last one left (every event does one to three), and the 3 x 3 pair search of a "
                  "disk drawn at random, the searches independent of one another (a collision does two, a "
                  "cell crossing one over a strip of three cells)."]
    return lines
