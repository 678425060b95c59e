"""Peak resident memory per disk of the exact engine, the LAMMPS engine and the C peer.

``python benchmarks/memory.py [--peer PATH] [--sizes 1e4,1e5,1e6] [--out benchmarks/results/memory]``
from the checkout's root (``--rederive``: OUT.md again from OUT.json): the elastic monodisperse gas
at area fraction 0.3 (the peer benchmark's family) at N = 1000 (the baseline) and each size, every
case a short run in a fresh child process under GNU time (its ru_maxrss: the child's own peak, not
this process's), beside the empty interpreter and ``granlmp check``.  Totals, bytes per disk, and
the slope of the peak in N.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path (its lammps.py would be
    HERE = Path(__file__).resolve().parent  # found as the LAMMPS Python module): the checkout's root instead
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
    sys.path.insert(0, str(HERE.parent))

from benchmarks.peer_edmd import AREA_FRACTION, BUILD_HINT, parse_peer_output  # noqa: E402
from benchmarks.reference_rates import REPO, bench_scene, machine  # noqa: E402
from benchmarks.scale import _tree  # noqa: E402
from granlmp.lammps.inputs import (DATA_NAME, INPUT_FILE, LOG_NAME, PREFIX,  # noqa: E402
                                   command_line, input_variables, write_data_file)
from granlmp.paths import file_sha256, write_text  # noqa: E402
from granlmp.rundir import RunDir, write_json  # noqa: E402

DEFAULT_OUT = Path("benchmarks/results/memory")
DEFAULT_SIZES = (10_000, 100_000, 1_000_000)
BASELINE_N = 1000
#: simulated time of each short run: exact engine (about 2 collisions per disk), LAMMPS (300 steps
#: at dt = 4.68e-4), the peer (its -t; it runs 10 time units more of its own start-up)
EXACT_TIME, EXACT_INTERVAL = 2.0, 1.0
LAMMPS_TIME, LAMMPS_INTERVAL = 0.14, 0.07
PEER_TIME = 2.0
#: period of the /proc sampler [s] (the process tree's resident memory; the fallback without GNU time)
SAMPLE_S = 0.05
GNU_TIME = "/usr/bin/time"
#: the cases, in the order of the table: key -> label
CASES = {
    "exact_api": "exact engine, Python API (Simulation, flights on)",
    "exact_run_mfp": "exact engine, `granlmp run`, mean free path on",
    "exact_run": "exact engine, `granlmp run`, mean free path off",
    "lammps_run_mfp": "LAMMPS engine, `granlmp run --engine lammps`, mean free path on",
    "lammps_run": "LAMMPS engine, `granlmp run --engine lammps`, mean free path off",
    "lammps_bare": "bare `lmp` (heated_box.in, same physics, no measurement)",
    "peer": "peer Graphical-EDMD (C, one thread, periodic box)",
}
BASELINES = {"python_empty": "empty interpreter (`python -c pass`)",
             "granlmp_check": "`granlmp check` of the N = 1000 scene (the CLI loaded, no run)"}
PEER_SKIPPED = f"peer skipped: no --peer given; {BUILD_HINT}"

_TIME_LINE = re.compile(r"^GRANLMP_MEM (\d+) ([0-9.]+) ([0-9.]+) ([0-9.]+) (-?\d+)$", re.M)


def parse_sizes(text: str) -> list[int]:
    """``1e4,1e5,1e6`` or ``10000,100000``: the sizes, integers >= 2; ArgumentTypeError naming --sizes."""
    try:
        values = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        values = []
    sizes = [int(v) for v in values if math.isfinite(v) and v == int(v)]
    if not values or len(sizes) != len(values) or min(sizes) < 2:
        raise argparse.ArgumentTypeError(f"--sizes: comma-separated integers >= 2 (1e4 allowed), got {text!r}")
    return sizes


def parse_time_output(text: str) -> dict:
    """The record GNU time wrote with ``-f 'GRANLMP_MEM %M %e %U %S %x'`` (the last one in ``text``).

    Returns ``max_rss_bytes`` (ru_maxrss of the child, KiB x 1024), ``wall_s``, ``cpu_s`` (user +
    system) and ``exit_status``.  ValueError if no record.
    """
    found = _TIME_LINE.findall(text)
    if not found:
        raise ValueError("no 'GRANLMP_MEM' record of GNU time in its output")
    kib, wall, user, system, code = found[-1]
    return {"max_rss_bytes": int(kib) * 1024, "wall_s": float(wall), "cpu_s": float(user) + float(system),
            "exit_status": int(code)}


def slope_fit(ns, peaks) -> dict:
    """Least-squares line peak = intercept + slope x N, and the marginal slope between consecutive sizes.

    ``slope_bytes_per_disk`` and ``intercept_bytes`` of the line; ``marginal`` a list of
    {n_from, n_to, bytes_per_disk}: (peak(n_to) - peak(n_from)) / (n_to - n_from), sizes sorted.
    ValueError with fewer than two distinct sizes.
    """
    pairs = sorted(zip((int(n) for n in ns), (float(p) for p in peaks)))
    if len({n for n, _ in pairs}) < 2:
        raise ValueError("a slope needs at least two distinct sizes")
    mn = sum(n for n, _ in pairs) / len(pairs)
    mp = sum(p for _, p in pairs) / len(pairs)
    slope = sum((n - mn) * (p - mp) for n, p in pairs) / sum((n - mn) ** 2 for n, _ in pairs)
    marginal = [{"n_from": a, "n_to": b, "bytes_per_disk": (pb - pa) / (b - a)}
                for (a, pa), (b, pb) in zip(pairs, pairs[1:]) if b != a]
    return {"slope_bytes_per_disk": slope, "intercept_bytes": mp - slope * mn, "marginal": marginal}


def _status(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of a process [bytes]; (0, 0) if it is gone."""
    rss = hwm = 0
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1]) * 1024
                elif line.startswith("VmHWM:"):
                    hwm = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return rss, hwm


def _comm(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/comm") as fh:
            return fh.read().strip()
    except OSError:
        return "?"


def measure(cmd: list[str], cwd: Path, env: dict | None = None) -> dict:
    """Run ``cmd`` in a fresh child process; its peak resident memory.

    Under GNU time (``/usr/bin/time``) when it is there: ``max_rss_bytes`` is the child's
    ru_maxrss, which a direct child of this process would not give (a child forked from a big
    parent starts with the parent's high-water mark).  Beside it, sampled every SAMPLE_S from
    /proc: the highest sum of VmRSS over the child's process tree, the sum of each process's last
    seen VmHWM, and how many processes the tree had (with one, ru_maxrss is the whole peak).
    Without GNU time ``max_rss_bytes`` is the sampled sum of VmHWM (``method`` says which).
    """
    cwd.mkdir(parents=True, exist_ok=True)
    record = cwd / "gnu_time.txt"
    gnu = Path(GNU_TIME).is_file() and os.access(GNU_TIME, os.X_OK)
    full = ([GNU_TIME, "-o", str(record), "-f", "GRANLMP_MEM %M %e %U %S %x"] if gnu else []) + cmd
    out_path, err_path = cwd / "child.stdout", cwd / "child.stderr"
    hwm, peak_tree, names = {}, [0], {}
    with open(out_path, "w") as out, open(err_path, "w") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(full, cwd=cwd, env=env, stdout=out, stderr=err)
        done = threading.Event()

        def watch():
            while not done.wait(SAMPLE_S):
                pids = [p for p in _tree(proc.pid) if not (gnu and p == proc.pid)]
                total = 0
                for p in pids:
                    rss, h = _status(p)
                    total += rss
                    if h:
                        hwm[p] = h
                        names.setdefault(p, _comm(p))
                peak_tree[0] = max(peak_tree[0], total)
        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        code = proc.wait()
        wall = time.perf_counter() - t0
        done.set()
        watcher.join()
    result = {"command": cmd, "wall_s": wall, "tree_rss_peak_sampled_bytes": peak_tree[0],
              "tree_hwm_sum_sampled_bytes": sum(hwm.values()), "processes": len(hwm),
              "process_names": sorted(names.values()),
              "stdout": out_path.read_text(errors="replace"), "stderr": err_path.read_text(errors="replace")}
    if gnu:
        try:
            timed = parse_time_output(record.read_text())
        except (OSError, ValueError) as exc:
            raise RuntimeError(f"{' '.join(cmd)}: GNU time wrote no record ({exc}); exit {code}") from None
        result.update(timed, method="GNU time ru_maxrss")
    else:
        result.update(max_rss_bytes=result["tree_hwm_sum_sampled_bytes"], exit_status=code,
                      method=f"sampled VmHWM every {SAMPLE_S} s")
    return result


def _scene(n: int, engine: str, mean_free_path: bool):
    """The elastic monodisperse gas of the peer benchmark (bench_scene, r = 1, specular walls), short."""
    scene = bench_scene(n, restitution=1.0, kind="specular")
    t, dt = (EXACT_TIME, EXACT_INTERVAL) if engine == "reference" else (LAMMPS_TIME, LAMMPS_INTERVAL)
    return scene.with_overrides({"name": f"memory-n{n}", "measure.mean_free_path": mean_free_path,
                                 "run.sampling_time": t, "run.sample_interval": dt})


_API_CHILD = """
import json, sys
import numpy as np
def status():
    out = {}
    for line in open('/proc/self/status'):
        if line.startswith(('VmRSS:', 'VmHWM:')):
            out[line.split(':')[0]] = int(line.split()[1]) * 1024
    return out
from benchmarks.reference_rates import bench_scene, new_simulation, _run_collisions
n = int(sys.argv[1])
imported = status()
sim = new_simulation(bench_scene(n, restitution=1.0, kind='specular'))
built = status()
run = _run_collisions(sim, 2 * n)
grow, fixed = sim.state_bytes()
arrays = {k: int(np.asarray(v).nbytes) for k, v in sim.kernel_arrays().items()}
print(json.dumps({'imported': imported, 'built': built, 'after_run': status(), 'collisions': run['collisions'],
                  'state_grow_bytes': grow, 'state_fixed_bytes': fixed, 'arrays': arrays}))
"""


def _case(key: str, n: int, work: Path, peer: Path | None) -> dict:
    """One case at N = n in its own scratch directory; the measurement and what the run did."""
    here = work / f"{key}_{n}"
    here.mkdir(parents=True)
    py = sys.executable
    if key == "exact_api":
        r = measure([py, "-c", _API_CHILD, str(n)], here, dict(os.environ, PYTHONPATH=str(REPO)))
        _check(r, key, n)
        r["child"] = json.loads(r["stdout"].strip().splitlines()[-1])
        r["work"] = f"{r['child']['collisions']} collisions"
    elif key.startswith(("exact_run", "lammps_run")):
        engine = "reference" if key.startswith("exact") else "lammps"
        scene = _scene(n, engine, key.endswith("_mfp"))
        scene_file = here / "scene.toml"
        scene_file.write_text(scene.to_toml())
        r = measure([py, "-m", "granlmp.cli", "run", str(scene_file), "--engine", engine, "--quiet",
                     "--out", str(here / "run")], here)
        _check(r, key, n)
        s = RunDir(here / "run").read_summary()
        r["summary"] = {k: s.get(k) for k in ("n_particles", "collisions", "steps", "wall_time_s")}
        if s.get("n_particles") != n:
            raise RuntimeError(f"{key} at N = {n}: the run has {s.get('n_particles')} disks")
        r["work"] = (f"{s.get('collisions')} collisions" if engine == "reference"
                     else f"{s.get('steps')} steps")
    elif key == "lammps_bare":
        scene = _scene(n, "lammps", False)
        write_data_file(here / DATA_NAME, scene)
        variables = input_variables(scene, str(here / PREFIX), start="data", data=str(here / DATA_NAME),
                                    drive="lmp", events=0)
        binary, env = lmp_binary()
        r = measure([binary, "-in", str(INPUT_FILE), "-log", str(here / LOG_NAME), "-screen", "none"]
                    + command_line(variables), here, env)
        _check(r, key, n)
        log = (here / LOG_NAME).read_text(errors="replace")
        loops = re.findall(r"Loop time of [0-9.eE+-]+ on \d+ procs for (\d+) steps with (\d+) atoms", log)
        if not loops or any(int(a) != n for _, a in loops):
            raise RuntimeError(f"bare lmp at N = {n}: its log has no loop of {n} atoms")
        r["work"] = f"{sum(int(s) for s, _ in loops)} steps"
    elif key == "peer":
        cmd = [str(peer), "-N", str(n), "--phi", str(AREA_FRACTION), "--sizeratio", "1", "--xs", "0",
               "-t", repr(PEER_TIME)]
        r = measure(cmd, here, dict(os.environ, OMP_NUM_THREADS="1"))  # exits 1 when done: its parsed output decides
        parsed = parse_peer_output(r["stdout"])
        if parsed.get("n") != n or parsed.get("area_fraction") != AREA_FRACTION or parsed.get("restitution") != 1.0:
            raise RuntimeError(f"the peer ran another gas than asked (N = {n}, phi = {AREA_FRACTION}): "
                               f"N = {parsed.get('n')}, phi = {parsed.get('area_fraction')}")
        r["work"] = f"{parsed['collisions']} collisions (3 digits)"
    else:
        raise KeyError(key)
    r["n"] = n
    for k in ("stdout", "stderr"):
        r[k] = r[k][-2000:]
    return r


_LMP_CHILD = """
import json, os
import lammps.executable as e  # sets LD_LIBRARY_PATH and LAMMPS_PLUGIN_PATH as the venv's lmp script does
print(json.dumps({'binary': os.path.join(e.ROOT_DIR, 'lmp'),
                  'env': {k: os.environ[k] for k in ('LD_LIBRARY_PATH', 'LAMMPS_PLUGIN_PATH') if k in os.environ}}))
"""


def lmp_binary() -> tuple[str, dict]:
    """The wheel's real lmp binary and the environment its ``lmp`` script gives it.

    The venv's ``lmp`` is a Python script that runs the binary as a child: measured through it,
    ru_maxrss would be the larger of the two processes, not LAMMPS's.
    """
    done = subprocess.run([sys.executable, "-c", _LMP_CHILD], capture_output=True, text=True, check=True)
    found = json.loads(done.stdout.strip().splitlines()[-1])
    return found["binary"], dict(os.environ, **found["env"])


def _check(r: dict, key: str, n: int) -> None:
    if r["exit_status"] != 0:
        raise RuntimeError(f"{key} at N = {n} ({' '.join(r['command'][:4])} ...) exited {r['exit_status']}: "
                           f"{r['stderr'].strip()[-400:]}")


def benchmark(sizes: list[int], peer: Path | None, keep: Path | None = None) -> dict:
    """Every case at BASELINE_N and each size, the baselines first; progress lines with elapsed time."""
    t0 = time.perf_counter()
    keys = [k for k in CASES if k != "peer" or peer is not None]
    ns = sorted({BASELINE_N, *sizes})
    report = {"area_fraction": AREA_FRACTION, "sizes": ns, "baseline_n": BASELINE_N, "machine_before": machine(),
              "memory_bytes": os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"),
              "peer": {"path": str(peer), "sha256": file_sha256(peer), "threads": 1} if peer else None,
              "times": {"exact": EXACT_TIME, "lammps": LAMMPS_TIME, "peer": PEER_TIME},
              "baselines": {}, "cases": {k: {} for k in keys}}
    with tempfile.TemporaryDirectory(prefix="granlmp_memory_", dir=keep) as tmp:
        work = Path(tmp)
        base_scene = work / "check.toml"
        base_scene.write_text(_scene(BASELINE_N, "reference", True).to_toml())
        for engine in ("reference", "lammps"):  # unmeasured: numba's cache and the plugin's build are warm
            warm = work / f"warm_{engine}"
            warm.mkdir()
            (warm / "scene.toml").write_text(_scene(200, engine, True).to_toml())
            subprocess.run([sys.executable, "-m", "granlmp.cli", "run", str(warm / "scene.toml"), "--engine", engine,
                            "--quiet", "--out", str(warm / "run")], check=True, cwd=warm, stdout=subprocess.DEVNULL)
        print(f"[{time.perf_counter() - t0:7.1f} s] warm-up runs of both engines done (not measured)", flush=True)
        for key, cmd in (("python_empty", [sys.executable, "-c", "pass"]),
                         ("granlmp_check", [sys.executable, "-m", "granlmp.cli", "check", str(base_scene)])):
            r = measure(cmd, work / key)
            _check(r, key, 0)
            r.pop("stdout"), r.pop("stderr")
            report["baselines"][key] = r
            print(f"[{time.perf_counter() - t0:7.1f} s] {BASELINES[key]}: {r['max_rss_bytes'] / 2**20:.1f} MiB",
                  flush=True)
        for n in ns:
            for key in keys:
                print(f"[{time.perf_counter() - t0:7.1f} s] N = {n:,}: {key} ...", flush=True)
                r = _case(key, n, work, peer)
                report["cases"][key][str(n)] = r
                print(f"[{time.perf_counter() - t0:7.1f} s] N = {n:,}: {key}: peak "
                      f"{r['max_rss_bytes'] / 2**20:.1f} MiB, {r['max_rss_bytes'] / n:,.0f} B/disk "
                      f"({r['work']}, {r['wall_s']:.1f} s, "
                      f"{r['processes']} process(es))", flush=True)
    for key, rows in report["cases"].items():
        fit_ns = [int(n) for n in rows]
        report["cases"][key] = {"label": CASES[key], "by_n": rows,
                                "fit": slope_fit(fit_ns, [rows[str(n)]["max_rss_bytes"] for n in fit_ns])}
    report["machine_after"] = machine()
    report["python"] = platform.python_version()
    report["elapsed_s"] = time.perf_counter() - t0
    return report


def _mib(b: float) -> str:
    return f"{b / 2**20:,.1f} MiB"


def table(report: dict) -> list[str]:
    """The markdown table: per case, the total peak and bytes per disk at each N, and the slopes."""
    ns = report["sizes"]
    head = "| case | " + " | ".join(f"N = {n:,}" for n in ns) + " | slope (least squares) | last step |"
    lines = [head, "| --- |" + " --- |" * (len(ns) + 2)]
    for key, case in report["cases"].items():
        cells = []
        for n in ns:
            r = case["by_n"].get(str(n))
            cells.append(f"{_mib(r['max_rss_bytes'])} ({r['max_rss_bytes'] / n:,.0f} B/disk)" if r else "-")
        fit = case["fit"]
        last = fit["marginal"][-1]
        cells += [f"{fit['slope_bytes_per_disk']:,.0f} B/disk + {_mib(fit['intercept_bytes'])}",
                  f"{last['bytes_per_disk']:,.0f} B/disk ({last['n_from']:,} → {last['n_to']:,})"]
        lines.append(f"| {case['label']} | " + " | ".join(cells) + " |")
    return lines


def markdown(report: dict) -> str:
    mb, ma = report["machine_before"], report["machine_after"]
    b = report["baselines"]
    t = report["times"]
    lines = ["# Peak memory per disk: exact engine, LAMMPS engine, C peer (`python benchmarks/memory.py`)", "",
             f"Elastic monodisperse gas at area fraction {report['area_fraction']} (r = 1; ours in a square box with "
             "specular walls, the peer in a periodic square). Each cell is one short run in a fresh child process: "
             f"the exact engine {t['exact']:g} time units, LAMMPS {t['lammps']:g} time units (the steps are in "
             f"memory.json), the peer -t {t['peer']:g}; one rank, one thread. Peak = ru_maxrss of the child as GNU "
             "time reports it (the child's own high-water mark, the interpreter, numba and LAMMPS included: "
             "nothing subtracted); per disk = peak / N. "
             f"Machine: {mb['platform']}, {mb['cpus']} CPUs, {_mib(report['memory_bytes'])}; load average before "
             f"{mb['load_average'][0]:.2f}, after {ma['load_average'][0]:.2f}.", "",
             f"Baselines: {BASELINES['python_empty']} {_mib(b['python_empty']['max_rss_bytes'])}; "
             f"{BASELINES['granlmp_check']} {_mib(b['granlmp_check']['max_rss_bytes'])}. "
             f"N = {report['baseline_n']:,} is the smallest size of each row, so the row's slope shows what one "
             "more disk costs without the fixed part.", ""]
    if report["peer"] is None:
        lines += [PEER_SKIPPED.replace("peer skipped", "The peer was skipped") + ".", ""]
    else:
        lines += [f"Peer: `{report['peer']['path']}` (sha256 {report['peer']['sha256'][:12]}), OMP_NUM_THREADS=1.", ""]
    lines += table(report) + [""]
    lines.append("Slope: the least-squares line of the peak over every N of the row (slope + intercept); "
                 "last step: the peak's growth between the two largest sizes over their difference in N.")
    many = [f"{k} at N = {n} ({', '.join(r['process_names'])})" for k, c in report["cases"].items()
            for n, r in c["by_n"].items() if r["processes"] > 1]
    if many:
        lines.append(f"More than one process was seen in: {', '.join(many)} (ru_maxrss is the largest one's).")
    api = report["cases"].get("exact_api")
    if api:
        n_min, n_max = min(int(n) for n in api["by_n"]), max(int(n) for n in api["by_n"])
        child, first = api["by_n"][str(n_max)]["child"], api["by_n"][str(n_min)]["child"]
        setup = [c["built"]["VmRSS"] - c["imported"]["VmRSS"] for c in (first, child)]
        per_disk = (setup[1] - setup[0]) / (n_max - n_min) if n_max > n_min else math.nan
        arrays = sorted(child["arrays"].items(), key=lambda kv: -kv[1])
        top = ", ".join(f"{k} {v / n_max:,.0f}" for k, v in arrays[:6])
        lines += ["", f"The exact engine's own state (`Simulation.state_bytes()`) at N = {n_max:,}: "
                  f"{child['state_grow_bytes'] / n_max:,.0f} B/disk in the arrays that grow with N and "
                  f"{_mib(child['state_fixed_bytes'])} of fixed buffers; the largest arrays, in B/disk: {top}. "
                  f"The child's resident memory after the imports {_mib(child['imported']['VmRSS'])}, after the set-up "
                  f"(placement and the engine's arrays) {_mib(child['built']['VmRSS'])} (high-water "
                  f"{_mib(child['built']['VmHWM'])}), after {child['collisions']:,} collisions "
                  f"{_mib(child['after_run']['VmRSS'])}. What the set-up adds grows by {per_disk:,.0f} B per "
                  f"added disk from N = {n_min:,} to {n_max:,}, {per_disk - child['state_grow_bytes'] / n_max:,.0f} B "
                  "more than the engine's arrays hold: still resident after the set-up, not the run's."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/memory.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--peer", type=Path, default=None, help="the built Graphical-EDMD binary (its a.out)")
    parser.add_argument("--sizes", type=parse_sizes, default=list(DEFAULT_SIZES),
                        help="comma-separated, e.g. 1e4,1e5,1e6")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="written as OUT.json and OUT.md")
    parser.add_argument("--rederive", action="store_true", help="rewrite OUT.md from OUT.json, running nothing")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    json_path, md_path = args.out.with_suffix(".json"), args.out.with_suffix(".md")
    if args.rederive:
        try:
            report = json.loads(json_path.read_text())
        except (OSError, ValueError) as exc:
            print(f"--rederive: cannot read {json_path}: {exc}", file=sys.stderr)
            return 2
        write_text(md_path, markdown(report))
        print("\n".join(table(report)))
        print(f"wrote {md_path} from {json_path}")
        return 0
    if args.peer is not None and not (args.peer.is_file() and os.access(args.peer, os.X_OK)):
        print(f"--peer: not an executable file: {args.peer}", file=sys.stderr)
        return 2
    if args.peer is None:
        print(PEER_SKIPPED, flush=True)
    else:
        args.peer = args.peer.resolve()
    if not shutil.which(GNU_TIME):
        print(f"{GNU_TIME} not found: the peaks are sampled VmHWM every {SAMPLE_S} s", flush=True)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    report = benchmark(args.sizes, args.peer)
    md = markdown(report)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(json_path, report)
    write_text(md_path, md)
    print("\n".join(table(report)))
    print(f"wrote {json_path} and {md_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
