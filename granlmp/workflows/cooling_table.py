"""The exact engine's cooling rate in homogeneous cooling (Haff), as an effective chi across area fractions.

Per point and seed: an elastic box (specular walls) equilibrated, then switched to restitution r and left
to cool.  zeta / (sqrt(pi) (1 - r^2) n sqrt(T)) is measured in the bulk (disks 5 d from the walls, their
collisions and peculiar temperature), and over the whole box from the energy dissipated and from Haff's
law.  Each point goes to its own file in --out (resumed); the table to analysis/theory/data/cooling_measured.csv.
``python -m granlmp.workflows.cooling_table --out runs/cooling [--only 0.05,0.5]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from granlmp.analysis.theory import cooling_measured, enskog, eos_measured
from granlmp.errors import GranlmpError, RunDirRefused
from granlmp.paths import write_text
from granlmp.placement import initial_state
from granlmp.reference import engine as reference_engine
from granlmp.reference import params_from_scene
from granlmp.scene import scene_from_dict
from granlmp.workflows.eos_table import commit

#: the campaign's points, the order they are made in (the check point first)
AREA_FRACTIONS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.65)
#: the campaign's settings (see :func:`measure_seed` for what each does)
SETTINGS = {"restitution": 0.95, "n_particles": 8000, "seeds": 32, "equilibration": 30.0, "skip": 2.0,
            "log_drop": 0.7, "samples": 40, "margin": 5.0}
#: collisions per disk of the window of an elastic run (restitution 1: the collision rate's check)
ELASTIC_WINDOW = 7.0
POINT_FORMAT = 3  # the version of a point file: a file of another version is not ours to reuse


def side_of(n_particles: int, area_fraction: float) -> float:
    """Square box side [length] whose centres' area (side - 1)^2 holds n at pi n / 4 = area_fraction."""
    return 1.0 + math.sqrt(math.pi * n_particles / (4.0 * area_fraction))


def wall_factor(length: float, width: float) -> float:
    """The box's collision rate over the bulk's at the same n (uniform density, isotropic velocities):
    1 - (1/pi) x (share of the centres' area within 1 d of its edge); tests/test_cooling.py derives it."""
    area = (length - 1.0) * (width - 1.0)
    return 1.0 - (area - (length - 3.0) * (width - 3.0)) / area / math.pi


def hcs_a2(restitution: float) -> float:
    """a2 of the homogeneous cooling state of disks (van Noije & Ernst, Granular Matter 1, 57 (1998))."""
    r = restitution
    return 16.0 * (1.0 - r) * (1.0 - 2.0 * r * r) / (57.0 - 25.0 * r + 30.0 * r * r * (1.0 - r))


def a2_factor(restitution: float) -> float:
    """zeta over its Maxwellian value at first Sonine order: (1 - a2/16) x (1 + 3 a2/16) / (1 - a2/16)."""
    return 1.0 + 3.0 * hcs_a2(restitution) / 16.0


def _scene(n, side, restitution, seed):
    return scene_from_dict({
        "name": "cooling", "system": {"n_particles": n, "length": side, "width": side,
                                      "restitution": restitution, "initial_temperature": 1.0},
        "heated_wall": {"kind": "specular"},
        "run": {"seed": seed, "equilibration_time": 0.0, "sampling_time": 2.0, "sample_interval": 1.0, "blocks": 2},
        "measure": {"mean_free_path": False, "velocity_histograms": False, "bins": 4}})


#: disks per cell, on average, of the coarse-grained flow taken out of the temperature (see :class:`_Bulk`)
FLOW_CELL_DISKS = 20


def peculiar_temperature(x, y, vx, vy, side: float, density: float):
    """Each disk's |v - u_cell|^2 / (2 (1 - 1/N_cell)) [energy]: its temperature about the mean velocity of
    its cell (cells of about :data:`FLOW_CELL_DISKS` disks), unbiased for independent velocities; NaN in a
    cell of one disk.  The cooling state's shear and clustering modes grow from noise: this leaves their
    flow, at wavelengths above two cells, out of T."""
    cells = max(1, int(side / math.sqrt(FLOW_CELL_DISKS / density)))
    ix = np.minimum((x / side * cells).astype(np.int64), cells - 1).clip(0)
    iy = np.minimum((y / side * cells).astype(np.int64), cells - 1).clip(0)
    cell = ix * cells + iy
    count = np.bincount(cell, minlength=cells * cells).astype(float)
    ux = np.bincount(cell, vx, cells * cells) / np.maximum(count, 1.0)
    uy = np.bincount(cell, vy, cells * cells) / np.maximum(count, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return ((vx - ux[cell]) ** 2 + (vy - uy[cell]) ** 2) / (2.0 * (1.0 - 1.0 / count[cell]))


class _Bulk:
    """The disks whose centres lie ``margin`` or more from every wall at an interval's start: their own
    collisions over the interval (the kernel's per-disk event count), their density and peculiar
    temperature (:func:`peculiar_temperature`); and the whole box's peculiar temperature at each end."""

    def __init__(self, sim, side: float, margin: float):
        self.arrays, self.side, self.margin = sim.kernel_arrays(), side, margin
        self.density = sim.n / (side - 1.0) ** 2
        self.rates, self.densities, self.box_temperatures, self.flow_shares = [], [], [], []

    def _state(self, t: float):
        a = self.arrays
        vx, vy = np.asarray(a["vx"]), np.asarray(a["vy"])
        lag = t - np.asarray(a["tloc"])
        x, y = np.asarray(a["rx"]) + vx * lag, np.asarray(a["ry"]) + vy * lag
        temp = peculiar_temperature(x, y, vx, vy, self.side, self.density)
        return x, y, temp, 0.5 * (vx * vx + vy * vy)

    def start(self, t: float) -> None:
        m = self.margin
        x, y, temp, kinetic = self._state(t)
        self.inside = (x > m) & (x < self.side - m) & (y > m) & (y < self.side - m)
        self.count, self.t0 = np.array(self.arrays["count"]), t
        self.temp_ratio, self.temp0 = np.nanmean(temp[self.inside]) / np.nanmean(temp), np.nanmean(temp)
        self.box_temperatures.append(self.temp0)
        self.flow_shares.append(1.0 - self.temp0 / kinetic.mean())

    def stop(self, t: float) -> None:
        density = self.inside.sum() / (self.side - 2.0 * self.margin) ** 2
        temp1 = np.nanmean(self._state(t)[2])
        sqrt_t = 0.5 * (math.sqrt(self.temp0) + math.sqrt(temp1)) * math.sqrt(self.temp_ratio)
        hits = (np.array(self.arrays["count"]) - self.count)[self.inside].mean()
        # a disk's count rises by one at each of its collisions (2 n chi sqrt(pi T) per unit time)
        self.rates.append(hits / (t - self.t0) / (2.0 * density * math.sqrt(math.pi) * sqrt_t))
        self.densities.append(density)
        self.end_temperature = temp1


def _sample(sim, bulk: _Bulk, duration: float, samples: int) -> list:
    """Advance ``sim`` by ``duration`` in ``samples`` intervals, the bulk measured over each; the rows
    (t, T, collisions, energy dissipated, TC collisions) at the intervals' ends and start."""
    t_a, n = sim.time, sim.n
    rows = []
    for k in range(samples + 1):
        t_k = t_a + k * duration / samples
        if k:
            code = sim.advance(t_k, 10 ** 12)
            if code != reference_engine.core.DONE:
                raise RuntimeError(f"reference_sim stopped with code {code} at t = {sim.time}")
            bulk.stop(t_k)
        if k < samples:
            bulk.start(t_k)
        cnt = sim.counters()
        rows.append((t_k, sim.kinetic_energy() / n, cnt["collisions"], cnt["energy_dissipated"], cnt["tc_collisions"]))
    return rows


def measure_seed(area_fraction: float, n_particles: int, restitution: float, seed: int, *,
                 equilibration: float = 30.0, skip: float = 2.0, log_drop: float = 0.7,
                 samples: int = 40, margin: float = 5.0) -> dict:
    """One free-cooling run: the effective chi in the bulk, and the whole box's two estimators.

    The scene's start (seed: placement and velocities, granlmp.placement) is equilibrated elastically for
    ``equilibration`` collisions per disk, its velocities scaled to T = 1, then cooled at ``restitution``:
    after ``skip`` collisions per disk (the cooling state's a2 and pair structure set in), T_a at t_a, it is
    sampled ``samples`` times over the time Enskog (Henderson) gives for ln T to fall by ``log_drop``, short
    enough that shear and clustering modes grow at most by sqrt(T_a / T_b) from thermal noise.

    The whole box, c = sqrt(pi) (1 - r^2) n, n = N / (side - 1)^2 [1/length^2] (not corrected for walls):

    * ``chi_dissipation`` = (E_diss(t_b) - E_diss(t_a)) / N / (c int T^(3/2) dt) (trapezoid): the energy
      lost in collisions per unit time;
    * ``chi_haff_fit`` = 2 s / c, s the least-squares slope of T^(-1/2) against t (Haff's law);
    * ``collision_factor`` = collisions / N / (n sqrt(pi) int T^(1/2) dt) (chi (1 - a2/16) in theory) and
      ``loss_factor`` = E_diss / sum over intervals of collisions (1 - r^2) T (log-mean T of the interval),
      ((1 + 3 a2/16) / (1 - a2/16)).

    The bulk (centres ``margin`` or more from every wall at each interval's start, :class:`_Bulk`):
    ``bulk_area_fraction`` = pi n_b / 4 and ``bulk_collision_factor`` = their collisions per disk per unit
    time / (2 n_b sqrt(pi T_b)), free of the walls' layers, T_b the bulk's peculiar temperature
    (:func:`peculiar_temperature`: the flow of the growing shear modes left out); ``bulk_chi`` =
    bulk_collision_factor x ``peculiar_loss_factor`` (the whole box's loss per collision over (1 - r^2)
    T_peculiar); ``flow_share`` = 1 - T_peculiar / T, the kinetic energy in the coarse-grained flow.  ``elastic_collision_factor``: the same
    bulk rate in the elastic equilibrium just before the switch (:data:`ELASTIC_WINDOW` collisions per disk),
    which is chi there exactly: the engine's own contact value, measured the same way.  At restitution 1
    only the collision factors are measured.
    """
    side = side_of(n_particles, area_fraction)
    density = n_particles / (side - 1.0) ** 2
    start = time.process_time()
    chi_guess = float(enskog.contact_value(area_fraction))
    elastic_scene = _scene(n_particles, side, 1.0, seed)
    sim = reference_engine.Simulation(params_from_scene(elastic_scene), *initial_state(elastic_scene))
    while sim.counters()["collisions"] < equilibration * n_particles:
        sim.advance(math.inf, 4 * n_particles)
    # the equilibrium's own collision rate in the bulk, over ELASTIC_WINDOW collisions per disk
    temp_eq = sim.kinetic_energy() / n_particles
    equilibrium = _Bulk(sim, side, margin)
    _sample(sim, equilibrium, ELASTIC_WINDOW / (density * chi_guess * math.sqrt(math.pi * temp_eq)), samples)
    positions, velocities = sim.positions_at(sim.time), sim.velocities()
    velocities *= math.sqrt(n_particles / sim.kinetic_energy())
    sim = reference_engine.Simulation(params_from_scene(_scene(n_particles, side, restitution, seed)),
                                      positions, velocities)
    while sim.counters()["collisions"] < skip * n_particles:
        sim.advance(math.inf, max(1, n_particles // 8))
    c = math.sqrt(math.pi) * (1.0 - restitution ** 2) * density
    t_a, temp_a = sim.time, sim.kinetic_energy() / n_particles
    if restitution < 1.0:
        duration = 2.0 * (math.exp(log_drop / 2.0) - 1.0) / (c * chi_guess * math.sqrt(temp_a))
    else:  # elastic: no cooling; the collision rate alone, over ELASTIC_WINDOW collisions per disk
        duration = ELASTIC_WINDOW / (density * chi_guess * math.sqrt(math.pi * temp_a))
    bulk = _Bulk(sim, side, margin)
    rows = _sample(sim, bulk, duration, samples)
    t, temp, coll, lost, tc = (np.array(col, dtype=float) for col in zip(*rows))
    dt = np.diff(t)
    t32 = np.sum(0.5 * (temp[1:] ** 1.5 + temp[:-1] ** 1.5) * dt)
    t12 = np.sum(0.5 * (temp[1:] ** 0.5 + temp[:-1] ** 0.5) * dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_log = np.diff(temp) / np.diff(np.log(temp))
    d_lost, d_coll = lost[-1] - lost[0], coll[-1] - coll[0]
    elastic = restitution == 1.0  # the chi estimators and the loss are 0 / 0 there
    loss = math.nan if elastic else d_lost / np.sum(np.diff(coll) * t_log) / (1.0 - restitution ** 2)
    # the loss per collision over (1 - r^2) T_peculiar (the mean of each interval's ends)
    t_pec = np.array(bulk.box_temperatures + [bulk.end_temperature])
    loss_pec = math.nan if elastic else d_lost / np.sum(np.diff(coll) * 0.5 * (t_pec[1:] + t_pec[:-1])) \
        / (1.0 - restitution ** 2)
    bulk_rate = float(np.mean(bulk.rates))
    return {"seed": seed, "chi_dissipation": math.nan if elastic else d_lost / n_particles / (c * t32),
            "chi_haff_fit": math.nan if elastic else 2.0 * np.polyfit(t - t_a, temp ** -0.5, 1)[0] / c,
            "collision_factor": d_coll / n_particles / (density * math.sqrt(math.pi) * t12),
            "loss_factor": loss, "peculiar_loss_factor": loss_pec, "bulk_collision_factor": bulk_rate,
            "bulk_chi": bulk_rate * loss_pec, "flow_share": float(np.mean(bulk.flow_shares)),
            "bulk_area_fraction": math.pi * float(np.mean(bulk.densities)) / 4.0,
            "elastic_collision_factor": float(np.mean(equilibrium.rates)),
            "log_temperature_drop": float(math.log(temp[-1] / temp_a)), "collisions_per_disk": d_coll / n_particles,
            "tc_collisions": int(tc[-1]), "side": side, "cpu_time_s": time.process_time() - start}


QUANTITIES = ("chi_dissipation", "chi_haff_fit", "collision_factor", "loss_factor", "peculiar_loss_factor",
              "bulk_collision_factor", "bulk_chi", "bulk_area_fraction", "elastic_collision_factor", "flow_share")
#: the whole box's rates, divided by :func:`wall_factor` in a row
WALL_CORRECTED = ("chi_dissipation", "chi_haff_fit", "collision_factor")


def _mean_sem(values):
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1) / math.sqrt(len(values)))


def measure_point(area_fraction: float, settings: dict = SETTINGS) -> dict:
    """A table row: the seeds' means with their standard errors (the seeds' scatter), the whole box's
    rates divided by :func:`wall_factor`, and Enskog's chi x :func:`a2_factor` at the bulk's area fraction."""
    s = settings
    if s["seeds"] < 2:
        raise ValueError("seeds: allowed >= 2 (the errors are the seeds' scatter)")
    opts = {k: s[k] for k in ("equilibration", "skip", "log_drop", "samples", "margin")}
    runs = [measure_seed(area_fraction, s["n_particles"], s["restitution"], seed + 1, **opts)
            for seed in range(s["seeds"])]
    side = runs[0]["side"]
    wall = wall_factor(side, side)
    row = {"nominal_area_fraction": area_fraction}
    for q in QUANTITIES:
        row[q], row[q + "_err"] = _mean_sem([r[q] / (wall if q in WALL_CORRECTED else 1.0) for r in runs])
    row["estimator_difference"], row["estimator_difference_err"] = _mean_sem(
        [(r["chi_dissipation"] - r["chi_haff_fit"]) / wall for r in runs])
    # the cooling state's effective chi over the equilibrium's own chi (both in the bulk, seed by seed)
    row["ratio_elastic"], row["ratio_elastic_err"] = _mean_sem(
        [r["bulk_chi"] / (r["elastic_collision_factor"] * a2_factor(s["restitution"])) for r in runs])
    phi_b = row.pop("bulk_area_fraction")
    row["area_fraction"], row["area_fraction_err"] = phi_b, row.pop("bulk_area_fraction_err")
    row.update(restitution=s["restitution"], n_particles=s["n_particles"], side=side, margin=s["margin"],
               seeds=s["seeds"], cpu_time_s=sum(r["cpu_time_s"] for r in runs),
               tc_collisions=sum(r["tc_collisions"] for r in runs),
               log_temperature_drop=float(np.mean([r["log_temperature_drop"] for r in runs])))
    return row


def choose_estimator(row: dict) -> None:
    """The row's effective chi: the bulk's (the walls' layers left out), and the theory's columns: Enskog's
    chi x a2 with the measured (the shipped EOS table's, at the time the table is written: a point file
    holds only measurements), Henderson's and Luding's contact values, and the ratio to the first (the
    error with the measured EOS's interpolated error in quadrature; none below 0.40, Henderson's there)."""
    phi, factor = row["area_fraction"], a2_factor(row["restitution"])
    row.update(enskog_measured=float(eos_measured.contact_value(phi)) * factor,
               enskog_henderson=float(enskog.contact_value(phi, "henderson")) * factor,
               enskog_luding=float(enskog.contact_value(phi, "luding")) * factor, a2_factor=factor)
    row["effective_chi"], row["effective_chi_err"] = row["bulk_chi"], row["bulk_chi_err"]
    chi, chi_err = (float(v) for v in eos_measured.contact_value(row["area_fraction"], with_error=True))
    row["ratio_measured"] = ratio = row["effective_chi"] / row["enskog_measured"]
    row["ratio_measured_err"] = ratio * math.hypot(row["effective_chi_err"] / row["effective_chi"], chi_err / chi)


def point_path(out: Path, area_fraction: float) -> Path:
    return Path(out) / f"point_phi{area_fraction:.3f}.json"


def load_point(path: Path, settings: dict) -> dict | None:
    """The point's finished row if ``path`` holds one made with ``settings``; None if there is no file.

    A file there that this module did not write (not JSON, another format or other settings) is refused,
    never overwritten: RunDirRefused, one line."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        ours = data.get("format") == POINT_FORMAT and data.get("made_by") == __name__
    except (ValueError, AttributeError, OSError):
        ours = False
    if not ours:
        raise RunDirRefused(f"{path}: not a point file of {__name__}; move it away or choose another --out")
    if data.get("settings") != settings:
        raise RunDirRefused(f"{path}: made with other settings ({data.get('settings')}); choose another --out")
    return data["row"]


def run_points(out: Path, area_fractions, settings: dict = SETTINGS, log=None) -> list[dict]:
    """Each point measured and written to its own file in ``out`` (atomically), or read back when done."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for phi in area_fractions:
        path = point_path(out, phi)
        row = load_point(path, settings)
        if row is None:
            row = measure_point(phi, settings)
            write_text(path, json.dumps({"format": POINT_FORMAT, "made_by": __name__, "settings": settings,
                                         "commit": commit(), "row": row}, indent=1) + "\n")
            if log:
                log(f"phi {phi}: bulk {row['bulk_chi']:.4f} +- {row['bulk_chi_err']:.4f} at {row['area_fraction']:.4f}; "
                    f"box {row['chi_dissipation']:.4f} +- {row['chi_dissipation_err']:.4f} (Haff fit "
                    f"{row['chi_haff_fit']:.4f} +- {row['chi_haff_fit_err']:.4f}), {row['cpu_time_s']:.1f} s")
        elif log:
            log(f"phi {phi}: done already ({path})")
        rows.append(row)
    return rows


def write_table(rows: list[dict], path: Path, provenance: str) -> None:
    """The table as CSV sorted by area fraction, '#' provenance lines first (atomic write)."""
    lines = [f"# {line}" for line in provenance.splitlines()] + [",".join(cooling_measured.COLUMNS)]
    for r in sorted(rows, key=lambda r: r["area_fraction"]):
        lines.append(",".join(str(int(r[k])) if k in cooling_measured.COUNTS else repr(float(r[k]))
                              for k in cooling_measured.COLUMNS))
    write_text(path, "\n".join(lines) + "\n")


def provenance(rows: list[dict], settings: dict, command: str) -> str:
    """The table's '#' lines: what was measured, how, and the estimators' agreement (computed)."""
    s = settings
    pulls = [r["estimator_difference"] / r["estimator_difference_err"] for r in rows]
    box = [(r["chi_dissipation"] - r["bulk_chi"]) / math.hypot(r["chi_dissipation_err"], r["bulk_chi_err"])
           for r in rows]
    done = {r["nominal_area_fraction"] for r in rows}
    elastic = [(r["elastic_collision_factor"] / eos_measured.contact_value(r["area_fraction"]) - 1.0) for r in rows]
    return "\n".join([
        "The exact engine's (reference_sim) cooling rate in homogeneous cooling, as the effective chi =",
        "zeta / (sqrt(pi) (1 - r^2) n d sqrt(T)), zeta = -d ln T/dt.  Square boxes with elastic walls,",
        f"r = {s['restitution']}, N = {s['n_particles']}, {s['seeds']} seeds a point; elastic equilibration "
        f"{s['equilibration']:g} collisions per disk, then {s['skip']:g} skipped at r,",
        f"then ln T measured to fall by about {s['log_drop']:g} ({s['samples']} intervals).",
        f"effective_chi: the bulk's (centres >= {s['margin']:g} d from every wall at each interval's start): their collisions",
        "per disk per unit time / (2 n_b sqrt(pi T_b)) x the whole box's loss per collision / ((1 - r^2) T), with T",
        f"the peculiar temperature about the mean velocity of cells of about {FLOW_CELL_DISKS} disks (flow_share = 1 - T_pec / T:",
        "the energy in the growing shear modes' flow, left out);",
        "area_fraction = pi n_b / 4 of that bulk (the walls hold more than their share: nominal_area_fraction is",
        "pi N / (4 (side - 1)^2)).  The whole box's chi_dissipation (energy dissipated per unit time) and",
        "chi_haff_fit (Haff's law, T^(-1/2) linear in t), at the nominal n and divided by the uniform wall layer's",
        "1 - layer share / pi, differ from each other by (dissipation - Haff fit) / value = "
        + ", ".join(f"{r['estimator_difference'] / r['chi_dissipation']:+.2%}" for r in rows) + ",",
        "or / paired error = " + ", ".join(f"{p:+.1f}" for p in pulls) + " (the Haff fit weighs a drift of chi",
        "over the window, e.g. the growing flow, otherwise than the dissipation's integral);",
        "and differ from the bulk's by (box - bulk) / error = " + ", ".join(f"{p:+.1f}" for p in box)
        + " (the walls' layering, beyond the uniform layer).",
        "Errors: standard errors of the seeds' means.  enskog_* = Enskog's Maxwellian chi(area_fraction)",
        "(measured EOS, eos_measured; Henderson; Luding) x a2_factor = 1 + 3 a2 / 16 (van Noije & Ernst 1998);",
        "ratio_measured = effective_chi / enskog_measured; ratio_elastic = effective_chi / (elastic_collision_factor x",
        "a2_factor), elastic_collision_factor the same bulk's collision rate in the elastic equilibrium before the",
        "switch (chi exactly there): it differs from eos_measured's chi by "
        + ", ".join(f"{e:+.1%}" for e in elastic) + ".  TC collisions over the campaign: "
        f"{sum(r.get('tc_collisions', 0) for r in rows)}.",
        f"made by: {command}", f"commit: {commit()}",
        "points of the campaign not in this table: "
        + (", ".join(f"{p:g}" for p in AREA_FRACTIONS if p not in done) or "none")])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granlmp.workflows.cooling_table", description=__doc__)
    parser.add_argument("--out", default="runs/cooling", help="directory of the point files (done points are reused)")
    parser.add_argument("--only", default="", help="comma-separated area fractions of AREA_FRACTIONS, e.g. 0.05,0.5")
    parser.add_argument("--table", default=str(cooling_measured.TABLE), help="where to write the table")
    args = parser.parse_args(argv)
    points = list(AREA_FRACTIONS)
    if args.only:
        try:
            wanted = [float(v) for v in args.only.split(",") if v]
        except ValueError:
            print(f"--only: {args.only!r}; allowed comma-separated numbers of {list(AREA_FRACTIONS)}", file=sys.stderr)
            return 2
        unknown = [v for v in wanted if v not in AREA_FRACTIONS]
        if unknown:
            print(f"--only: {unknown[0]}; allowed {list(AREA_FRACTIONS)}", file=sys.stderr)
            return 2
        points = [p for p in points if p in wanted]
    try:
        run_points(Path(args.out), points, log=lambda line: print(line, file=sys.stderr))
        # the table holds every point done in --out, whatever --only measured this time
        rows = [row for phi in AREA_FRACTIONS if (row := load_point(point_path(args.out, phi), SETTINGS))]
    except GranlmpError as err:
        print(err, file=sys.stderr)
        return err.exit_status
    for row in rows:
        choose_estimator(row)
    command = f"python -m granlmp.workflows.cooling_table --out {args.out}" + (f" --only {args.only}" if args.only else "")
    write_table(rows, Path(args.table), provenance(rows, SETTINGS, command))
    print(f"{len(rows)} of {len(AREA_FRACTIONS)} points written to {args.table}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
