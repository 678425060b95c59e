"""The reference benchmark's rates: its scenes, and collisions and events per second of the kernels.

Shared by the sections of ``python benchmarks/reference.py`` (benchmarks/reference.py): the
square box of :func:`bench_scene`, the rates measured on the kernel calls
(:func:`_run_collisions`), in steady state, in the interpreter and after a fixed number of
collisions per disk, and the machine they were measured on.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granlmp.placement import initial_state
from granlmp.reference.params import params_from_scene
from granlmp.scene import Scene, scene_from_dict
from reference_sim import core
from reference_sim.simulation import Simulation

#: the checkout's root: the interpreter's subprocess imports benchmarks from there
REPO = Path(__file__).resolve().parents[1]


def bench_scene(n: int, area_fraction: float = 0.3, restitution: float = 0.99, kind: str = "thermal",
                **reference) -> Scene:
    """A square box of n disks at the area fraction, thermal wall, flights recorded."""
    side = math.sqrt(n * math.pi / 4 / area_fraction)
    return scene_from_dict({
        "name": f"bench-n{n}",
        "system": {"n_particles": n, "length": side, "width": side, "restitution": restitution},
        "heated_wall": {"kind": kind},
        "run": {"equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": True},
        "reference": reference,
    })


def new_simulation(scene: Scene) -> Simulation:
    """The exact engine's simulation of ``scene``, from the scene's initial state."""
    return Simulation(params_from_scene(scene), *initial_state(scene))


def _run_collisions(sim, target: int) -> dict:
    """Advance until ``target`` more collisions; return rates measured on the kernel calls."""

    start = sim.counters()
    t = sim.time
    # advance in slices of simulated time sized from the current collision rate
    wall = cpu = 0.0
    while sim.counters()["collisions"] - start["collisions"] < target:
        t += 1.0
        t0, c0 = time.perf_counter(), time.process_time()
        while sim.advance(t, 10 ** 12) == core.FLUSH_FLIGHTS:
            sim.take_flights()
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    end = sim.counters()
    coll = end["collisions"] - start["collisions"]
    events = end["events"] - start["events"]
    # per CPU second as well: on a shared machine the wall-clock rate also measures the load
    return {"collisions": coll, "events": events, "wall_s": wall, "collisions_per_s": coll / wall,
            "events_per_s": events / wall, "cpu_s": cpu, "collisions_per_cpu_s": coll / cpu,
            "events_per_cpu_s": events / cpu, "simulated_time": sim.time,
            "cell_crossings_per_collision": (end["cell_crossings"] - start["cell_crossings"]) / coll,
            "stale_per_collision": (end["stale_events"] - start["stale_events"]) / coll}


def measure_steady(n: int, equilibration: float, collisions: int) -> tuple[dict, dict]:
    """Compiled rates at N = n in steady state; returns (result, state for the interpreter)."""

    scene = bench_scene(n)
    sim = new_simulation(scene)
    _run_collisions(sim, 1000)  # compile (or load the cache) and warm up
    while sim.time < equilibration:
        _run_collisions(sim, 100_000)
    result = _run_collisions(sim, collisions)
    state = {"positions": sim.positions_at(sim.time), "velocities": sim.velocities(), "time": sim.time}
    return result, state


def measure_interpreted(n: int, state: dict, seconds: float) -> dict:
    """The same kernels under NUMBA_DISABLE_JIT=1, from the compiled run's steady state."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "state.npz"
        np.savez(path, **state)
        code = (
            "import json, sys, time, numpy as np\n"
            "from benchmarks.reference_rates import bench_scene, _run_collisions\n"
            "from granlmp.reference.params import params_from_scene\n"
            "from reference_sim.simulation import Simulation, JIT_ENABLED\n"
            "assert not JIT_ENABLED\n"
            f"s = np.load({str(path)!r})\n"
            f"sim = Simulation(params_from_scene(bench_scene({n})), s['positions'], s['velocities'], float(s['time']))\n"
            "_run_collisions(sim, 2000)\n"
            "t0 = time.perf_counter(); total = None\n"
            "res = {'collisions': 0, 'events': 0, 'wall_s': 0.0, 'cpu_s': 0.0}\n"
            f"while time.perf_counter() - t0 < {seconds}:\n"
            "    r = _run_collisions(sim, 5000)\n"
            "    for k in res: res[k] += r[k]\n"
            "res['collisions_per_s'] = res['collisions'] / res['wall_s']\n"
            "res['events_per_s'] = res['events'] / res['wall_s']\n"
            "res['collisions_per_cpu_s'] = res['collisions'] / res['cpu_s']\n"
            "res['events_per_cpu_s'] = res['events'] / res['cpu_s']\n"
            "print(json.dumps(res))\n")
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True, cwd=REPO)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure_fresh(n: int, collisions_per_disk: float = 30.0, warmup_per_disk: float = 20.0,
                  min_collisions: int = 3_000_000, elastic: bool = False) -> dict:
    """Compiled rates at N = n after ``warmup_per_disk`` collisions per disk.

    ``elastic``: r = 1 and all walls specular, an equilibrium gas whose state is the
    same at every N and every time, so that only the algorithm's cost differs.
    """

    scene = bench_scene(n, restitution=1.0, kind="specular") if elastic else bench_scene(n)
    t0 = time.perf_counter()
    sim = new_simulation(scene)
    setup = time.perf_counter() - t0
    _run_collisions(sim, int(warmup_per_disk * n))
    result = _run_collisions(sim, max(int(collisions_per_disk * n), min_collisions))
    result["setup_s"] = setup
    return result


def machine() -> dict:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "load_average": list(os.getloadavg())}


def _print(title: str, r: dict) -> None:
    print(f"{title}: {r['collisions_per_s']:,.0f} collisions/s, {r['events_per_s']:,.0f} events/s "
          f"(per CPU second: {r['collisions_per_cpu_s']:,.0f} and {r['events_per_cpu_s']:,.0f}; "
          f"{r['collisions']:,} collisions in {r['wall_s']:.2f} s)", flush=True)

