"""Scalars of the whole box: the bulk's density and temperature and the wall pressures.

They are kept as series of samples in :class:`analysis.blocking.Blocking`, whose
memory grows as the logarithm of the run's length: their errors come from a
blocking analysis that finds the correlation time itself, since the kinetic
energy of a small gas at a thermal wall wanders over hundreds of time units,
longer than a scene's blocks may be.  A series is one run's, continued through
its checkpoints; ``merge`` combines the series of different runs (tags) as
independent, and refuses two series of the same run, which cannot be joined.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.blocking import Blocking, combine
from analysis.blocks import BlockAccumulator, ratio_and_error
from analysis.frames import Frame


class BulkObservable:
    """Density and temperature of the bulk: disks whose centres are at least ``margin`` from
    every wall, away from the layering next to the walls (for the equation of state).

    Parameters
    ----------
    length, width : float [length]
    margin : float [length]
    block_time, t_start, tag : as :class:`BlockAccumulator`.
    """

    QUANTITIES = ("frames", "count", "v2")

    def __init__(self, length: float, width: float, margin: float, block_time: float,
                 t_start: float = 0.0, tag=0):
        self.length, self.width, self.margin = float(length), float(width), float(margin)
        self.area = max(self.length - 2 * margin, 0.0) * max(self.width - 2 * margin, 0.0)
        self.acc = BlockAccumulator(self.QUANTITIES, (1,), block_time, t_start, tag)
        self.series: dict = {}  # tag -> analysis.blocking.Blocking of (count, sum v^2) per frame

    def update(self, frame: Frame) -> tuple[float, float]:
        """Add the frame; return its bulk density and rho T [energy/length^2]."""
        x, y = frame.positions[:, 0], frame.positions[:, 1]
        m = self.margin
        inside = (x >= m) & (x <= self.length - m) & (y >= m) & (y <= self.width - m)
        v = frame.velocities[inside]
        count, v2 = float(inside.sum()), float((v * v).sum())
        self.acc.add(frame.time, np.array([[1.0], [count], [v2]]))
        if not hasattr(self, "series"):  # checkpoints of older versions
            self.series = {}
        self.series.setdefault(self.acc.tag, Blocking(2)).add([count, v2])
        return (count / self.area, 0.5 * v2 / self.area) if self.area > 0 else (math.nan, math.nan)

    def merge(self, other: "BulkObservable") -> "BulkObservable":
        self.acc.merge(other.acc)
        mine, theirs = getattr(self, "series", {}), getattr(other, "series", {})
        for tag, series in theirs.items():
            if tag in mine:
                raise ValueError(f"cannot merge two series of run {tag!r}")
            mine[tag] = series
        self.series = mine
        return self

    def results(self) -> dict[str, float]:
        """``bulk_density`` [1/length^2] and ``bulk_temperature`` (<v^2>/2), with errors.

        The errors are those of the per-frame series by blocking (:mod:`analysis.blocking`):
        the temperature of a small gas wanders over hundreds of time units, longer than
        a scene's blocks may be.  ``bulk_errors_converged`` says whether the run was
        long enough for that wander."""
        if self.area <= 0:
            return {}
        s = self.acc.stacked()
        rho, rho_err = ratio_and_error(s["count"], s["frames"] * self.area)
        t, t_err = ratio_and_error(0.5 * s["v2"], s["count"])
        out = {"bulk_margin": self.margin, "bulk_density": float(rho[0]), "bulk_density_err": float(rho_err[0]),
               "bulk_temperature": float(t[0]), "bulk_temperature_err": float(t_err[0])}
        series = [v for v in getattr(self, "series", {}).values() if v.n]
        if series:
            _, count_err, ok_rho = combine(series, [1.0, 0.0])
            _, v2_ratio_err, ok_t = combine(series, ratio=(1, 0))
            out["bulk_density_err"] = count_err / self.area
            out["bulk_temperature_err"] = 0.5 * v2_ratio_err
            out["bulk_errors_converged"] = bool(ok_rho and ok_t)
        return out


class WallObservable:
    """Pressure on the elastic walls and its standard error by blocking (:mod:`analysis.blocking`).

    The far wall (x = L, span W), its middle half (W/4 <= y <= 3W/4, span W/2: away
    from the corners its normal stress is the bulk pressure) and the two side walls
    (y = 0 and y = W, span 2 L).  Engines add, per sampling interval, the momentum
    each received and the interval's duration; each interval's pressure, momentum over
    (span x duration), is one sample of a correlated series.

    Parameters
    ----------
    length, width : float [length]
    tag : hashable
        Names the run; runs of different tags are independent series.
    """

    WALLS = ("far_wall", "far_wall_mid", "side_walls")

    def __init__(self, length: float, width: float, tag=0):
        self.spans = np.array([float(width), 0.5 * float(width), 2.0 * float(length)])
        self.tag = tag
        self.series: dict = {}
        self.last = np.zeros(len(self.WALLS))

    def add(self, time: float, duration: float, momenta, bulk=(math.nan, math.nan)) -> None:
        """Momenta [momentum] received by (far wall, its middle half, side walls) in the
        ``duration`` [time] that ends at ``time``, and the bulk's (rho, rho T) in the frame
        at ``time`` (for the compressibility factor, with the covariance of P and T)."""
        if not duration > 0:
            raise ValueError(f"duration must be > 0, got {duration!r}")
        series = self.series.setdefault(self.tag, Blocking(len(self.WALLS) + 2))
        series.add(np.concatenate([np.asarray(momenta, dtype=float) / (self.spans * duration),
                                   np.asarray(bulk, dtype=float)]))

    def add_cumulative(self, time: float, duration: float, momenta, bulk=(math.nan, math.nan)) -> None:
        """As :meth:`add`, from momenta summed since the start of the sampling window."""
        momenta = np.asarray(momenta, dtype=float)
        self.add(time, duration, momenta - self.last, bulk)
        self.last = momenta

    def merge(self, other: "WallObservable") -> "WallObservable":
        for tag, series in other.series.items():
            if tag in self.series:
                raise ValueError(f"cannot merge two series of run {tag!r}")
            self.series[tag] = series
        return self

    def pressures(self) -> dict[str, tuple[float, float, bool]]:
        """(pressure [energy/length^2], standard error, converged) of each wall; empty before
        any sample."""
        if not self.series:
            return {}
        m = len(self.WALLS) + 2
        return {wall: combine(list(self.series.values()), np.eye(m)[i]) for i, wall in enumerate(self.WALLS)}

    def compressibility(self) -> tuple[float, float, bool]:
        """Z = P / (rho T) [-] from the middle half of the far wall and the bulk: value, error,
        converged.

        The ratio of the means, its error that of the series P - Z rho T: the kinetic
        energy of a small gas wanders slowly and P follows it, so the ratio decorrelates
        far faster than either.  NaN without bulk samples."""
        if not self.series:
            return math.nan, math.nan, False
        return combine(list(self.series.values()), ratio=(1, len(self.WALLS) + 1))

    def results(self) -> dict:
        """For summary.json: ``pressure_<wall>_err``, ``pressure_errors_converged`` and the
        compressibility factor ``compressibility_far_wall_mid`` with its error.

        The pressures themselves (total momentum over span and sampling time) the engines
        report from their own tallies; they equal the means here."""
        p = self.pressures()
        out = {f"pressure_{wall}_err": err for wall, (_, err, _) in p.items()}
        if p:
            out["pressure_errors_converged"] = all(ok for _, _, ok in p.values())
            z, z_err, z_ok = self.compressibility()
            if math.isfinite(z):
                out["compressibility_far_wall_mid"] = z
                out["compressibility_far_wall_mid_err"] = z_err
                out["compressibility_error_converged"] = z_ok
        return out
