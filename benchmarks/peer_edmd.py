"""Side by side: the exact kernel against the C peer Graphical-EDMD (Syrocco/Graphical-EDMD).

``python benchmarks/peer_edmd.py --peer PATH [--n 1000,10000,100000] [--rounds 3]`` from the
checkout's root: the elastic monodisperse gas at area fraction 0.3 on both, interleaved, each
round at each N; collisions per CPU second and per wall second of each, and the ratios (ours
over the peer's).  Without ``--peer`` the peer is skipped, saying so, and only our kernel is
timed.  No peer code is in the repository: docs/reference_engine.md ("The C peer") says how to
build it.  Results go to ``--out`` (.json and .md).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __name__ == "__main__":  # as a script this directory is first on sys.path (its lammps.py would be
    HERE = Path(__file__).resolve().parent  # found as the LAMMPS Python module): the checkout's root instead
    sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
    sys.path.insert(0, str(HERE.parent))

from benchmarks.reference_rates import machine, measure_fresh  # noqa: E402
from granlmp.paths import file_sha256, write_text  # noqa: E402
from granlmp.rundir import write_json  # noqa: E402

AREA_FRACTION = 0.3
DEFAULT_OUT = Path("benchmarks/results/peer_edmd")
BUILD_HINT = ("build it with: git clone https://github.com/Syrocco/Graphical-EDMD && cd Graphical-EDMD "
              "&& make (docs/reference_engine.md, 'The C peer')")
#: the peer's collision count is printed to 3 significant digits: its relative error
PEER_COUNT_PRECISION = 5e-3

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_NUMBER = r"([-+0-9.eE]+|nan|inf)"
_PROGRESS = re.compile(rf"│\s*{_NUMBER}/{_NUMBER}\s.*?coll = {_NUMBER}\s+Energy = {_NUMBER}\s+"
                       rf"Pressure = {_NUMBER}")
_HEADER = {"n": r"\bN = (\d+)", "dt_noise": r"Δt = " + _NUMBER, "restitution": r"α = " + _NUMBER,
           "gamma": r"γ = " + _NUMBER, "noise_temperature": r"\bT = " + _NUMBER,
           "area_fraction": r"[φΦ] = " + _NUMBER, "size_ratio": r"rat = " + _NUMBER, "length": r"\bL = " + _NUMBER}


def parse_peer_output(text: str) -> dict:
    """The peer's standard output: its settings, each progress record, and the last one's values.

    Returns ``settings`` (BOUNDARY CONDITIONS, THERMOSTAT, ... as printed), the header's numbers
    (n, area_fraction, size_ratio, length, restitution, ...), ``records`` (time, tmax,
    collisions, energy_per_disk, pressure at each progress line) and, from the last record,
    ``collisions``, ``simulated_time`` and ``energy_per_disk``.  The peer prints the collision
    count to 3 significant digits (:data:`PEER_COUNT_PRECISION`).  ValueError if the text has no
    progress record.
    """
    clean = _ANSI.sub("", text)
    out: dict = {"settings": {}}
    for line in re.split(r"[\r\n]+", clean):
        m = re.match(r"^([A-Z][A-Z ]+): (.+?)\s*$", line)
        if m:
            out["settings"][m.group(1)] = m.group(2)
    for key, pattern in _HEADER.items():
        m = re.search(pattern, clean)
        if m:
            out[key] = int(m.group(1)) if key == "n" else float(m.group(1))
    out["records"] = [{"time": float(t), "tmax": float(tm), "collisions": int(round(float(c))),
                       "energy_per_disk": float(e), "pressure": float(p)}
                      for t, tm, c, e, p in _PROGRESS.findall(clean)]
    if not out["records"]:
        raise ValueError("no progress record ('n° coll = ...') in the peer's output")
    last = out["records"][-1]
    out.update(collisions=last["collisions"], simulated_time=last["time"],
               energy_per_disk=last["energy_per_disk"])
    return out


def run_peer(peer: Path, n: int, tmax: float) -> dict:
    """One run of the peer binary, on one thread, in a scratch directory: its output parsed, CPU and wall s."""
    cmd = [str(peer), "-N", str(n), "--phi", str(AREA_FRACTION), "--sizeratio", "1", "--xs", "0",
           "-t", repr(float(tmax))]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    with tempfile.TemporaryDirectory(prefix="peer_edmd_") as tmp:  # the peer writes dump/ in its cwd
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, errors="replace")
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        result = parse_peer_output(proc.stdout)
    except ValueError as exc:
        raise RuntimeError(f"the peer ({' '.join(cmd)}) exited {proc.returncode}: {exc}; "
                           f"stderr: {proc.stderr.strip()[-300:]}") from None
    result.pop("records")
    asked = {"n": n, "area_fraction": AREA_FRACTION, "size_ratio": 1.0, "restitution": 1.0}
    wrong = {k: result.get(k) for k, v in asked.items() if result.get(k) != v}
    if wrong or result["settings"].get("THERMOSTAT") != "OFF":
        raise RuntimeError(f"the peer ran another gas than asked ({asked}): {wrong or result['settings']}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    result.update(command=cmd, returncode=proc.returncode, cpu_s=cpu, wall_s=wall)
    return result


def measure_peer(peer: Path, n: int, target: int, warmup_per_disk: float = 20.0) -> dict:
    """The peer's rates on ``target`` collisions: a long run less a short one (start-up and warm-up).

    The short run (about ``warmup_per_disk`` collisions per disk) measures the start-up cost
    and the collision rate per time unit, from which the long run's end time is chosen.
    """
    short = run_peer(peer, n, 40.0)
    per_time = short["collisions"] / short["simulated_time"]
    long = run_peer(peer, n, short["simulated_time"] + target / per_time)
    coll = long["collisions"] - short["collisions"]
    cpu, wall = long["cpu_s"] - short["cpu_s"], long["wall_s"] - short["wall_s"]
    return {"collisions": coll, "cpu_s": cpu, "wall_s": wall, "collisions_per_cpu_s": coll / cpu,
            "collisions_per_s": coll / wall, "short": short, "long": long}


def benchmark(args) -> dict:
    report = {"area_fraction": AREA_FRACTION, "sizes": args.n, "rounds": args.rounds,
              "machine_before": machine(), "peer": None, "runs": []}
    if args.peer:
        report["peer"] = {"path": str(args.peer), "sha256": file_sha256(args.peer), "threads": 1}
    for r in range(args.rounds):
        for n in args.n:
            target = max(int(30 * n), args.min_collisions)
            row = {"round": r + 1, "n": n}
            order = ("ours", "peer") if r % 2 == 0 else ("peer", "ours")  # interleaved, alternating
            for who in order:
                if who == "ours":
                    row["ours"] = measure_fresh(n, elastic=True, min_collisions=args.min_collisions)
                elif args.peer:
                    row["peer"] = measure_peer(args.peer, n, target)
            if "peer" in row:
                row["ratio_cpu"] = row["ours"]["collisions_per_cpu_s"] / row["peer"]["collisions_per_cpu_s"]
                row["ratio_wall"] = row["ours"]["collisions_per_s"] / row["peer"]["collisions_per_s"]
            report["runs"].append(row)
            print(_line(row), flush=True)
    report["machine_after"] = machine()
    return report


def _line(row: dict) -> str:
    o = row["ours"]
    text = (f"round {row['round']}, N={row['n']}: ours {o['collisions_per_cpu_s']:,.0f} collisions/CPU s, "
            f"{o['collisions_per_s']:,.0f}/wall s")
    if "peer" in row:
        p = row["peer"]
        text += (f"; peer {p['collisions_per_cpu_s']:,.0f}/CPU s, {p['collisions_per_s']:,.0f}/wall s; "
                 f"ratio ours/peer {row['ratio_cpu']:.2f} per CPU s, {row['ratio_wall']:.2f} per wall s")
    return text


def markdown(report: dict) -> str:
    mb, ma = report["machine_before"], report["machine_after"]
    lines = ["# The exact kernel beside Graphical-EDMD", "",
             f"Elastic monodisperse gas at area fraction {report['area_fraction']}, {report['rounds']} rounds, "
             f"interleaved. Machine: {mb['platform']}, {mb['cpus']} CPUs, load average before "
             f"{mb['load_average']}, after {ma['load_average']}; both engines ran in turn under the same load, "
             "so the ratios are side by side while the rates themselves depend on the load.", ""]
    if report["peer"] is None:
        lines += ["The peer was not given (--peer): only our kernel was timed.", ""]
    else:
        lines += [f"Peer: `{report['peer']['path']}` (sha256 {report['peer']['sha256'][:12]}), one thread; its "
                  f"collisions are counted to {100 * PEER_COUNT_PRECISION:.1f}% (3 printed digits), "
                  "a long run less a short one.", ""]
    lines += ["| round | N | ours / CPU s | ours / wall s | peer / CPU s | peer / wall s | ratio CPU | ratio wall |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in report["runs"]:
        o, p = row["ours"], row.get("peer")
        cells = [f"{o['collisions_per_cpu_s']:,.0f}", f"{o['collisions_per_s']:,.0f}"]
        cells += ([f"{p['collisions_per_cpu_s']:,.0f}", f"{p['collisions_per_s']:,.0f}",
                   f"{row['ratio_cpu']:.2f}", f"{row['ratio_wall']:.2f}"] if p else ["-"] * 4)
        lines.append(f"| {row['round']} | {row['n']} | " + " | ".join(cells) + " |")
    if report["peer"] is not None:
        lines.append("")
        for n in report["sizes"]:
            cpu = [row["ratio_cpu"] for row in report["runs"] if row["n"] == n]
            wall = [row["ratio_wall"] for row in report["runs"] if row["n"] == n]
            lines.append(f"- N = {n}: ours over the peer {min(cpu):.2f}-{max(cpu):.2f} per CPU second, "
                         f"{min(wall):.2f}-{max(wall):.2f} per wall second.")
    return "\n".join(lines) + "\n"


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--n: comma-separated integers >= 2, got {text!r}") from None
    if not sizes or min(sizes) < 2:
        raise argparse.ArgumentTypeError(f"--n: comma-separated integers >= 2, got {text!r}")
    return sizes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/peer_edmd.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--peer", type=Path, default=None, help="the built Graphical-EDMD binary (its a.out)")
    parser.add_argument("--n", type=_sizes, default=[1000, 10_000, 100_000], help="comma-separated sizes")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--min-collisions", type=int, default=3_000_000,
                        help="collisions measured at each size at least (30 per disk otherwise)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="written as OUT.json and OUT.md")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.rounds < 1 or args.min_collisions < 1:
        print("--rounds and --min-collisions: integers >= 1", file=sys.stderr)
        return 2
    if args.peer is not None and not (args.peer.is_file() and os.access(args.peer, os.X_OK)):
        print(f"--peer: not an executable file: {args.peer}", file=sys.stderr)
        return 2
    if args.peer is None:
        print(f"peer comparison skipped: no --peer given; {BUILD_HINT}", flush=True)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    report = benchmark(args)
    report["python"] = platform.python_version()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    json_path, md_path = args.out.with_suffix(".json"), args.out.with_suffix(".md")
    write_json(json_path, report)
    write_text(md_path, markdown(report))
    print(f"wrote {json_path} and {md_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
