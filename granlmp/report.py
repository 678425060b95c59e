"""Reports: of any run directories (``granlmp report``) and of the reproduction
(``granlmp reproduce``): figures (PNG, matplotlib), ``report.md`` and ``results.json``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granlmp.rundir import RunDir


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_runs_report(rundirs: list[Path], out: Path) -> None:
    """Profiles of each run (one series per run) and a table of their summaries."""
    from analysis.plots import profile_figure
    out.mkdir(parents=True, exist_ok=True)
    runs, rows = {}, []
    for path in rundirs:
        rd = RunDir(path)
        summary = rd.read_summary()
        label = f"{path.name} ({summary['engine']})"
        runs[label] = rd.read_profiles()
        rows.append(f"| {path} | {summary['engine']} | {summary['status']} | "
                    f"{summary['n_particles']} | {summary['simulated_time']:.4g} | "
                    f"{summary['wall_time_s']:.1f} | {summary['collisions_sampled']} |")
    quantities = ["density_ratio", "temperature", "temperature_plus", "temperature_minus",
                  "mean_speed"]
    if any(np.isfinite(p["mean_free_path"]).any() for p in runs.values()):
        quantities.append("mean_free_path")
    fig = profile_figure(runs, quantities)
    fig.savefig(out / "profiles.png", dpi=110)
    _plt().close(fig)
    text = ["# granlmp report", "",
            "| run | engine | status | N | simulated time | wall time [s] | collisions sampled |",
            "| --- | --- | --- | --- | --- | --- | --- |", *rows, "", "![profiles](profiles.png)", ""]
    (out / "report.md").write_text("\n".join(text))
