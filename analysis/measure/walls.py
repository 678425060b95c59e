"""Scalars of the whole box: the bulk's density and temperature and the wall pressures.

They are kept as series of samples in :class:`granlmp.analysis.stats.correlated.Blocking`, whose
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

from granlmp.analysis.stats.correlated import Blocking, combine
from granlmp.analysis.stats.block_sums import BlockAccumulator, ratio_and_error
from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.state import StateError, check_tag, read_state, read_tags, state_array


def _series_state(series: dict) -> dict:
    """The series of runs (tag -> Blocking) as plain data: tags and states in one order."""
    return {"series_tags": list(series), "series": [s.state() for s in series.values()]}


def _series_from_state(state: dict, kind: str, m: int) -> dict:
    tags = read_tags(state, kind, "series_tags")
    if not isinstance(state["series"], list) or len(state["series"]) != len(tags):
        raise StateError(f"{kind} state: key 'series' must be a list as long as 'series_tags'")
    if len(set(tags)) != len(tags):
        raise StateError(f"{kind} state: key 'series_tags' names a run twice")
    series = {tag: Blocking.from_state(s) for tag, s in zip(tags, state["series"])}
    if any(s.m != m for s in series.values()):
        raise StateError(f"{kind} state: key 'series' holds series of other than {m} quantities")
    return series


def _merge_series(mine: dict, theirs: dict) -> None:
    """Add the independent series of other runs; two series of one run cannot be joined."""
    common = set(mine) & set(theirs)
    if common:
        raise ValueError(f"cannot merge two series of run {sorted(common, key=repr)[0]!r}")
    mine.update(theirs)


class BulkObservable:
    """Density and temperature of the bulk: disks whose centres are at least ``margin`` from
    every wall, away from the layering next to the walls (for the equation of state).

    Parameters
    ----------
    length, width : float [length]
    margin : float [length]
    block_time, t_start, tag : as :class:`BlockAccumulator`.
    """

    STATE_VERSION = 1
    QUANTITIES = ("frames", "count", "v2")

    def __init__(self, length: float, width: float, margin: float, block_time: float,
                 t_start: float = 0.0, tag=0):
        self.length, self.width, self.margin = float(length), float(width), float(margin)
        self.area = max(self.length - 2 * margin, 0.0) * max(self.width - 2 * margin, 0.0)
        self.acc = BlockAccumulator(self.QUANTITIES, (1,), block_time, t_start, tag)
        self.series: dict = {}  # tag -> granlmp.analysis.stats.correlated.Blocking of (count, sum v^2) per frame

    def update(self, frame: Frame) -> tuple[float, float]:
        """Add the frame; return its bulk density and rho T [energy/length^2]."""
        count, v2 = self.binned(frame)
        self.update_binned(np.array([[1.0], [count], [v2]]), frame.time)
        rho, rho_t = self.update_series([count], [v2])
        return float(rho[0]), float(rho_t[0])

    def binned(self, frame: Frame) -> tuple[float, float]:
        """The number of disks in the bulk and their sum of v^2 [energy] in one frame."""
        x, y = frame.positions[:, 0], frame.positions[:, 1]
        m = self.margin
        inside = (x >= m) & (x <= self.length - m) & (y >= m) & (y <= self.width - m)
        v = frame.velocities[inside]
        return float(inside.sum()), float((v * v).sum())

    def update_binned(self, sums: np.ndarray, time: float) -> None:
        """Add block sums already made by an engine: frames, disks in the bulk and their sum of
        v^2, shape (3, 1), of the frames of the block of ``time`` [time].  The per-frame series
        the errors come from is :meth:`update_series`."""
        sums = np.asarray(sums, dtype=float)
        if sums.shape != (3, 1):
            raise ValueError(f"binned bulk sums have shape {sums.shape}, expected (3, 1)")
        self.acc.update(time, sums)

    def update_series(self, counts, v2) -> tuple[np.ndarray, np.ndarray]:
        """Add frames, in order, to this run's series: disks in the bulk and their sum of v^2,
        each shape (F,); return each frame's bulk density [1/length^2] and rho T
        [energy/length^2] (NaN without a bulk)."""
        counts, v2 = np.asarray(counts, dtype=float), np.asarray(v2, dtype=float)
        self.series.setdefault(self.acc.tag, Blocking(2)).update_many(np.column_stack([counts, v2]))
        if self.area > 0:
            return counts / self.area, 0.5 * v2 / self.area
        return np.full(counts.shape, math.nan), np.full(counts.shape, math.nan)

    def merge(self, other: "BulkObservable") -> "BulkObservable":
        _merge_series(self.series, other.series)
        self.acc.merge(other.acc)
        return self

    def state(self) -> dict:
        """Plain-data state: ``length``, ``width``, ``margin``, the block sums ``acc``, and the
        per-frame series of each run (``series_tags``, ``series``: Blocking states)."""
        return {"version": self.STATE_VERSION, "length": self.length, "width": self.width,
                "margin": self.margin, "acc": self.acc.state(), **_series_state(self.series)}

    @classmethod
    def from_state(cls, state: dict) -> "BulkObservable":
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {"length": float, "width": float, "margin": float,
                                                    "acc": dict, "series_tags": list, "series": list})
        acc = BlockAccumulator.from_state(state["acc"], cls.QUANTITIES, (1,))
        self = cls(state["length"], state["width"], state["margin"], acc.block_time, acc.t_start, acc.tag)
        self.acc = acc
        self.series = _series_from_state(state, kind, 2)
        return self

    def results(self) -> dict[str, float]:
        """``bulk_density`` [1/length^2] and ``bulk_temperature`` (<v^2>/2), with errors.

        The errors are those of the per-frame series by blocking (:mod:`granlmp.analysis.stats.correlated`):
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
        series = [v for v in self.series.values() if v.n]
        if series:
            _, count_err, ok_rho = combine(series, [1.0, 0.0])
            _, v2_ratio_err, ok_t = combine(series, ratio=(1, 0))
            out["bulk_density_err"] = count_err / self.area
            out["bulk_temperature_err"] = 0.5 * v2_ratio_err
            out["bulk_errors_converged"] = bool(ok_rho and ok_t)
        return out


class WallObservable:
    """Pressure on the elastic walls and its standard error by blocking (:mod:`granlmp.analysis.stats.correlated`).

    The far wall (x = L, span W), its middle half (W/4 <= y <= 3W/4, span W/2: away
    from the corners its normal stress is the bulk pressure) and the two side walls
    (y = 0 and y = W, span 2 L).  Engines add, per sampling interval, the momentum
    each received and the interval's duration.  The pressure is the total momentum
    over (span x total duration); each interval's pressure, momentum over (span x
    duration), is one sample of a correlated series, which gives its error.

    Parameters
    ----------
    length, width : float [length]
    tag : int or str
        Names the run; runs of different tags are independent series.
    """

    STATE_VERSION = 1
    WALLS = ("far_wall", "far_wall_mid", "side_walls")
    #: keys of :meth:`results` that are the pressures themselves
    PRESSURE_KEYS = tuple(f"pressure_{wall}" for wall in WALLS)

    def __init__(self, length: float, width: float, tag=0):
        self.length, self.width = float(length), float(width)
        self.spans = np.array([self.width, 0.5 * self.width, 2.0 * self.length])
        self.tag = check_tag(tag)
        self.series: dict = {}
        self.last = np.zeros(len(self.WALLS))
        #: momentum [momentum] received by each wall and the time [time] it was received in,
        #: summed over all intervals (of all runs merged)
        self.total_momentum = np.zeros(len(self.WALLS))
        self.total_duration = 0.0

    def update(self, time: float, duration: float, momenta, bulk=(math.nan, math.nan)) -> None:
        """Momenta [momentum] received by (far wall, its middle half, side walls) in the
        ``duration`` [time] that ends at ``time``, and the bulk's (rho, rho T) in the frame
        at ``time`` (for the compressibility factor, with the covariance of P and T)."""
        if not duration > 0:
            raise ValueError(f"duration must be > 0, got {duration!r}")
        momenta = np.asarray(momenta, dtype=float)
        series = self.series.setdefault(self.tag, Blocking(len(self.WALLS) + 2))
        series.update(np.concatenate([momenta / (self.spans * duration), np.asarray(bulk, dtype=float)]))
        self.total_momentum += momenta
        self.total_duration += float(duration)

    def update_cumulative(self, time: float, duration: float, momenta, bulk=(math.nan, math.nan)) -> None:
        """As :meth:`update`, from momenta summed since the start of the sampling window."""
        momenta = np.asarray(momenta, dtype=float)
        self.update(time, duration, momenta - self.last, bulk)
        self.last = momenta.copy()

    def update_many(self, times, durations, momenta, bulk, cumulative: bool = False) -> None:
        """As :meth:`update` (or :meth:`update_cumulative`) for F intervals in order, with the same
        sums bit for bit.

        Parameters
        ----------
        times, durations : ndarray, shape (F,) [time]
        momenta : ndarray, shape (F, 3) [momentum]
        bulk : ndarray, shape (F, 2): (rho, rho T) of the frame at the end of each interval
        cumulative : bool
            ``momenta`` summed since the start of the sampling window.
        """
        durations = np.asarray(durations, dtype=float).reshape(-1)
        momenta = np.asarray(momenta, dtype=float).reshape(len(durations), len(self.WALLS))
        bulk = np.asarray(bulk, dtype=float).reshape(len(durations), 2)
        if not len(durations):
            return
        if not np.all(durations > 0):
            raise ValueError(f"durations must be > 0, got {durations[~(durations > 0)][0]!r}")
        if cumulative:
            received = np.diff(np.concatenate([self.last[None, :], momenta]), axis=0)
            self.last = momenta[-1].copy()
        else:
            received = momenta
        series = self.series.setdefault(self.tag, Blocking(len(self.WALLS) + 2))
        series.update_many(np.concatenate([received / (self.spans[None, :] * durations[:, None]), bulk], axis=1))
        # running sums in the order of the intervals, as the calls of update add them
        self.total_momentum = np.cumsum(np.concatenate([self.total_momentum[None, :], received]), axis=0)[-1]
        self.total_duration = float(np.cumsum(np.concatenate([[self.total_duration], durations]))[-1])

    def merge(self, other: "WallObservable") -> "WallObservable":
        if not np.array_equal(other.spans, self.spans):
            raise ValueError("cannot merge the walls of boxes of different sizes")
        _merge_series(self.series, other.series)
        self.total_momentum = self.total_momentum + other.total_momentum
        self.total_duration += other.total_duration
        return self

    def state(self) -> dict:
        """Plain-data state: ``length``, ``width``, ``tag``, ``last`` (the cumulative momenta
        last given), ``total_momentum`` and ``total_duration``, and the series of each run
        (``series_tags``, ``series``: Blocking states)."""
        return {"version": self.STATE_VERSION, "length": self.length, "width": self.width, "tag": self.tag,
                "last": self.last.copy(), "total_momentum": self.total_momentum.copy(),
                "total_duration": self.total_duration, **_series_state(self.series)}

    @classmethod
    def from_state(cls, state: dict) -> "WallObservable":
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {
            "length": float, "width": float, "tag": (int, str), "last": np.ndarray,
            "total_momentum": np.ndarray, "total_duration": float, "series_tags": list, "series": list})
        self = cls(state["length"], state["width"], state["tag"])
        self.last = state_array(state, kind, "last", float, (len(cls.WALLS),))
        self.total_momentum = state_array(state, kind, "total_momentum", float, (len(cls.WALLS),))
        self.total_duration = float(state["total_duration"])
        self.series = _series_from_state(state, kind, len(cls.WALLS) + 2)
        return self

    def pressures(self) -> dict[str, tuple[float, float, bool]]:
        """(mean of the intervals' pressures [energy/length^2], standard error, converged) of
        each wall; empty before any sample."""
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
        """For summary.json: the pressures ``pressure_<wall>`` (:attr:`PRESSURE_KEYS`: total
        momentum over span x total duration [energy/length^2]; None before any sample),
        their errors ``pressure_<wall>_err``, ``pressure_errors_converged`` and the
        compressibility factor ``compressibility_far_wall_mid`` with its error."""
        sampled = self.total_duration > 0
        out = {key: float(self.total_momentum[i] / (self.spans[i] * self.total_duration)) if sampled else None
               for i, key in enumerate(self.PRESSURE_KEYS)}
        p = self.pressures()
        out.update({f"pressure_{wall}_err": err for wall, (_, err, _) in p.items()})
        if p:
            out["pressure_errors_converged"] = all(ok for _, _, ok in p.values())
            z, z_err, z_ok = self.compressibility()
            if math.isfinite(z):
                out["compressibility_far_wall_mid"] = z
                out["compressibility_far_wall_mid_err"] = z_err
                out["compressibility_error_converged"] = z_ok
        return out
