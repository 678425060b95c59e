"""Streaming observables with block-averaged standard errors.

Every observable keeps, for each block of the sampling window, the sums it
needs (counts, sums of v^2, ...), so memory is bounded by blocks x bins
however long the run, and error bars come from the scatter between blocks
(correlated samples inside a block do not shrink them).

Blocks are keyed by ``(tag, index)``: ``index = ceil((t - t_start) / block_time) - 1``
and ``tag`` names the run (its seed).  :meth:`merge` adds sums of equal keys and
keeps the others, so one rule serves all three cases: two segments of a
resumed run (same tag: a block split by the interruption is joined), two MPI
ranks (same tag and index: sums add), two seeds (different tags: blocks
stack).

Ratio estimator.  A profile value is R = sum_b A_b / sum_b B_b (for example
A = sum of v_x^2, B = number of disk samples in the bin).  Its standard error
over n blocks is the delta-method one,

    se(R) = sqrt( sum_b (A_b - R B_b)^2 / (n (n - 1)) ) / mean_b(B_b),

which handles blocks of unequal weight.  Reading a result before any sample
was added raises :class:`NotComputedError`.

Scalars of the whole box (the bulk density and temperature, the wall pressures)
are also kept as series of samples in :class:`analysis.blocking.Blocking`, whose
memory grows as the logarithm of the run's length: their errors come from a
blocking analysis that finds the correlation time itself, since the kinetic
energy of a small gas at a thermal wall wanders over hundreds of time units,
longer than a scene's blocks may be.  A series is one run's, continued through
its checkpoints; :meth:`merge` combines the series of different runs (tags) as
independent, and refuses two series of the same run, which cannot be joined.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from analysis.frames import Frame

RHO_CLOSE = 2.0 / math.sqrt(3.0)


class NotComputedError(RuntimeError):
    """A result was read before any data was accumulated."""


def ratio_and_error(a_blocks: np.ndarray, b_blocks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R = sum(A)/sum(B) and its block standard error (see module docstring).

    Parameters
    ----------
    a_blocks, b_blocks : ndarray, shape (n_blocks, ...)

    Returns
    -------
    value, error : ndarray, shape (...); NaN where sum(B) = 0, error NaN with fewer than 2 blocks.
    """
    a = np.asarray(a_blocks, dtype=float)
    b = np.asarray(b_blocks, dtype=float)
    n = a.shape[0]
    sa, sb = a.sum(axis=0), b.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = np.where(sb > 0, sa / np.where(sb > 0, sb, 1.0), np.nan)
        if n < 2:
            return value, np.full_like(value, np.nan)
        resid = a - np.nan_to_num(value)[None, ...] * b
        var = (resid ** 2).sum(axis=0) / (n * (n - 1))
        mean_b = sb / n
        error = np.where(sb > 0, np.sqrt(var) / np.where(mean_b > 0, mean_b, 1.0), np.nan)
    return value, error


class BlockAccumulator:
    """Sums of several named quantities, per block.

    Parameters
    ----------
    names : sequence of str
        The quantities.
    shape : tuple
        Shape of each quantity's array (for example ``(bins,)``).
    block_time : float [time]
        Duration of one block.
    t_start : float [time]
        Start of the sampling window.
    tag : hashable
        Names the run (see module docstring); default 0.
    """

    def __init__(self, names, shape, block_time: float, t_start: float = 0.0, tag=0):
        if not block_time > 0:
            raise ValueError(f"block_time must be > 0, got {block_time!r}")
        self.names = tuple(names)
        self.shape = tuple(shape)
        self.block_time = float(block_time)
        self.t_start = float(t_start)
        self.tag = tag
        self.blocks: dict[tuple, np.ndarray] = {}

    def block_key(self, time: float) -> tuple:
        """Block b holds times in (t_start + b block_time, t_start + (b+1) block_time].

        Samples are taken at t_start + k dt, k = 1..n, and flights are counted at their end
        time, so the closed upper end puts the last sample in the last block.
        """
        return (self.tag, int(self.block_indices(np.array([time]))[0]))

    def block_indices(self, times: np.ndarray) -> np.ndarray:
        """Block index of each time (see :meth:`block_key`)."""
        index = np.ceil((np.asarray(times, float) - self.t_start) / self.block_time - 1e-9) - 1
        return np.maximum(index, 0).astype(np.int64)

    def add(self, time: float, sums: np.ndarray) -> None:
        """Add ``sums`` (shape ``(len(names),) + shape``) to the block of ``time``."""
        key = self.block_key(time)
        if key in self.blocks:
            self.blocks[key] += sums
        else:
            self.blocks[key] = np.array(sums, dtype=float, copy=True)

    def merge(self, other: "BlockAccumulator") -> "BlockAccumulator":
        if other.names != self.names or other.shape != self.shape:
            raise ValueError("cannot merge accumulators of different quantities or shapes")
        for key, val in other.blocks.items():
            if key in self.blocks:
                self.blocks[key] = self.blocks[key] + val
            else:
                self.blocks[key] = val.copy()
        return self

    @property
    def n_blocks(self) -> int:
        return len(self.blocks)

    def stacked(self) -> dict[str, np.ndarray]:
        """Each quantity as an array of shape (n_blocks,) + shape."""
        if not self.blocks:
            raise NotComputedError("no samples were accumulated")
        arr = np.stack([self.blocks[k] for k in sorted(self.blocks, key=repr)])
        return {name: arr[:, i] for i, name in enumerate(self.names)}

    def totals(self) -> dict[str, np.ndarray]:
        return {k: v.sum(axis=0) for k, v in self.stacked().items()}


def bin_edges(length: float, bins: int) -> np.ndarray:
    return np.linspace(0.0, length, bins + 1)


def reachable_fraction(edges: np.ndarray, length: float) -> np.ndarray:
    """Fraction of each bin in [d/2, L - d/2], where disk centres can be."""
    lo = np.clip(edges[:-1], 0.5, length - 0.5)
    hi = np.clip(edges[1:], 0.5, length - 0.5)
    return (hi - lo) / np.diff(edges)


def _bin_index(x: np.ndarray, length: float, bins: int) -> np.ndarray:
    idx = np.floor(x * (bins / length)).astype(np.int64)
    return np.clip(idx, 0, bins - 1)


class ProfileObservable:
    """Profiles in x of density and temperatures, from frames.

    Per bin, from the disks whose centre lies in it: rho (per unit area of the
    bin's full extent, bin width times W: the paper's eq. bcnorm normalisation),
    T_x = <v_x^2>, T_y = <v_y^2>, T = (T_x + T_y)/2 = <v^2>/2, T_plus and
    T_minus (<v^2>/2 over v_x > 0 and v_x < 0), <|v|>, the drift <v_x>, and
    the pressure from the paper's equation of state (eq. pressgen)
    P = rho T (rho_c + rho)/(rho_c - rho).

    Parameters
    ----------
    length, width : float [length]
    bins : int
    block_time : float [time]
    t_start : float [time]
    tag : hashable
    """

    QUANTITIES = ("frames", "count", "vx2", "vy2", "speed", "vx", "count_plus", "v2_plus",
                  "count_minus", "v2_minus")

    def __init__(self, length: float, width: float, bins: int, block_time: float,
                 t_start: float = 0.0, tag=0):
        self.length, self.width, self.bins = float(length), float(width), int(bins)
        self.edges = bin_edges(self.length, self.bins)
        self.acc = BlockAccumulator(self.QUANTITIES, (self.bins,), block_time, t_start, tag)

    def update(self, frame: Frame) -> None:
        x = frame.positions[:, 0]
        vx, vy = frame.velocities[:, 0], frame.velocities[:, 1]
        idx = _bin_index(x, self.length, self.bins)
        v2 = vx * vx + vy * vy
        plus = vx > 0
        minus = vx < 0
        b = self.bins
        sums = np.empty((len(self.QUANTITIES), b))
        sums[0] = 1.0
        sums[1] = np.bincount(idx, minlength=b)
        sums[2] = np.bincount(idx, vx * vx, minlength=b)
        sums[3] = np.bincount(idx, vy * vy, minlength=b)
        sums[4] = np.bincount(idx, np.sqrt(v2), minlength=b)
        sums[5] = np.bincount(idx, vx, minlength=b)
        sums[6] = np.bincount(idx[plus], minlength=b)
        sums[7] = np.bincount(idx[plus], v2[plus], minlength=b)
        sums[8] = np.bincount(idx[minus], minlength=b)
        sums[9] = np.bincount(idx[minus], v2[minus], minlength=b)
        self.acc.add(frame.time, sums)

    def merge(self, other: "ProfileObservable") -> "ProfileObservable":
        if not np.allclose(other.edges, self.edges):
            raise ValueError("cannot merge profiles with different bins")
        self.acc.merge(other.acc)
        return self

    @property
    def x(self) -> np.ndarray:
        """Bin centres [length]."""
        return 0.5 * (self.edges[:-1] + self.edges[1:])

    @property
    def n_frames(self) -> float:
        return float(self.acc.totals()["frames"][0])

    def results(self) -> dict[str, np.ndarray]:
        """Columns of ``profiles.csv`` (values and ``_err`` standard errors)."""
        s = self.acc.stacked()
        area = np.diff(self.edges) * self.width
        out: dict[str, np.ndarray] = {"x": self.x}
        rho, rho_err = ratio_and_error(s["count"], s["frames"] * area[None, :])
        out["area_fraction"], out["area_fraction_err"] = rho * math.pi / 4, rho_err * math.pi / 4
        out["density_ratio"], out["density_ratio_err"] = rho / RHO_CLOSE, rho_err / RHO_CLOSE
        tx, tx_err = ratio_and_error(s["vx2"], s["count"])
        ty, ty_err = ratio_and_error(s["vy2"], s["count"])
        t, t_err = ratio_and_error(0.5 * (s["vx2"] + s["vy2"]), s["count"])
        out["temperature"], out["temperature_err"] = t, t_err
        out["temperature_x"], out["temperature_x_err"] = tx, tx_err
        out["temperature_y"], out["temperature_y_err"] = ty, ty_err
        out["temperature_plus"], out["temperature_plus_err"] = ratio_and_error(0.5 * s["v2_plus"], s["count_plus"])
        out["temperature_minus"], out["temperature_minus_err"] = ratio_and_error(0.5 * s["v2_minus"], s["count_minus"])
        out["mean_speed"], out["mean_speed_err"] = ratio_and_error(s["speed"], s["count"])
        out["drift_x"], out["drift_x_err"] = ratio_and_error(s["vx"], s["count"])
        # pressure from eq. pressgen, error propagated per block (delta method on blocks)
        p_blocks = _pressgen_blocks(s, area)
        out["pressure_eos"] = pressure_pressgen(rho, t)
        out["pressure_eos_err"] = p_blocks
        out["reachable_fraction"] = reachable_fraction(self.edges, self.length)
        return out


def pressure_pressgen(rho, temperature):
    """The paper's equation of state (eq. pressgen): P = rho T (rho_c + rho)/(rho_c - rho).

    Parameters
    ----------
    rho : array_like [1/length^2]
    temperature : array_like [energy], the paper's T = <v^2>/2

    Returns
    -------
    P : ndarray [energy/length^2]; inf at and above close packing.
    """
    rho = np.asarray(rho, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rho < RHO_CLOSE, rho * temperature * (RHO_CLOSE + rho) / (RHO_CLOSE - rho), np.inf)


def _pressgen_blocks(s: dict, area: np.ndarray) -> np.ndarray:
    """Standard error of the pressgen pressure from the scatter of per-block pressures."""
    n = s["frames"].shape[0]
    if n < 2:
        return np.full(area.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho_b = s["count"] / (s["frames"] * area[None, :])
        t_b = 0.5 * (s["vx2"] + s["vy2"]) / s["count"]
        p_b = pressure_pressgen(rho_b, t_b)
        p_b = np.where(np.isfinite(p_b), p_b, np.nan)
        finite = np.sum(np.isfinite(p_b), axis=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # bins with < 2 finite blocks: NaN
            return np.where(finite >= 2, np.nanstd(p_b, axis=0, ddof=1), np.nan) / np.sqrt(
                np.maximum(finite, 1))


class FlightObservable:
    """Mean free path profile: mean free-flight length binned by where the flight starts.

    A flight runs from one collision of a disk to its next one, with a disk or
    a wall (the paper's Fig. 6 definition).  The engine reports each completed
    flight with its start x, its length and the time it ended; flights are
    counted in the block of their end time.

    Parameters
    ----------
    length : float [length]
    bins : int
    block_time, t_start, tag : as :class:`BlockAccumulator`.
    """

    QUANTITIES = ("flights", "length_sum")

    def __init__(self, length: float, bins: int, block_time: float, t_start: float = 0.0, tag=0):
        self.length, self.bins = float(length), int(bins)
        self.edges = bin_edges(self.length, self.bins)
        self.acc = BlockAccumulator(self.QUANTITIES, (self.bins,), block_time, t_start, tag)

    def update_flights(self, start_x: np.ndarray, lengths: np.ndarray, time) -> None:
        """Add completed flights, each counted in the block of its end time.

        Parameters
        ----------
        start_x : ndarray, shape (F,) [length]
        lengths : ndarray, shape (F,) [length]
        time : float or ndarray, shape (F,) [time]
            End time of all flights, or of each.
        """
        start_x, lengths = np.asarray(start_x, dtype=float), np.asarray(lengths, dtype=float)
        if len(start_x) == 0:
            return
        if np.ndim(time) == 0:
            groups = [(float(time), slice(None))]
        else:
            time = np.asarray(time, dtype=float)
            keys = self.acc.block_indices(time)
            groups = [(float(time[keys == k][0]), keys == k) for k in np.unique(keys)]
        for t, sel in groups:
            idx = _bin_index(start_x[sel], self.length, self.bins)
            sums = np.stack([np.bincount(idx, minlength=self.bins).astype(float),
                             np.bincount(idx, lengths[sel], minlength=self.bins)])
            self.acc.add(t, sums)

    def merge(self, other: "FlightObservable") -> "FlightObservable":
        self.acc.merge(other.acc)
        return self

    def results(self) -> dict[str, np.ndarray]:
        s = self.acc.stacked()
        value, err = ratio_and_error(s["length_sum"], s["flights"])
        return {"mean_free_path": value, "mean_free_path_err": err,
                "flights": s["flights"].sum(axis=0)}


class VelocityHistogramObservable:
    """P(v_x | x) and P(v_y | x) in slabs centred at chosen x.

    Parameters
    ----------
    length : float [length]
    centres : sequence of float [length]
        Slab centres.
    slab_width : float [length]
    v_max : float [length/time]
        Histograms cover [-v_max, v_max].
    n_bins : int
    block_time, t_start, tag : as :class:`BlockAccumulator`.
    """

    QUANTITIES = ("vx_counts", "vy_counts")

    def __init__(self, length: float, centres, slab_width: float, v_max: float, n_bins: int,
                 block_time: float, t_start: float = 0.0, tag=0):
        self.length = float(length)
        self.centres = np.asarray(centres, dtype=float)
        self.slab_width = float(slab_width)
        self.v_edges = np.linspace(-v_max, v_max, n_bins + 1)
        # outer columns count the overflow below -v_max and above v_max
        self.acc = BlockAccumulator(self.QUANTITIES, (len(self.centres), n_bins + 2),
                                    block_time, t_start, tag)
        self.moments = BlockAccumulator(("count", "vx", "vx2", "vx3", "vy2", "speed"),
                                        (len(self.centres),), block_time, t_start, tag)

    def update(self, frame: Frame) -> None:
        x = frame.positions[:, 0]
        vx, vy = frame.velocities[:, 0], frame.velocities[:, 1]
        nb = len(self.v_edges) - 1
        sums = np.zeros((2, len(self.centres), nb + 2))
        mom = np.zeros((6, len(self.centres)))
        for k, c in enumerate(self.centres):
            sel = np.abs(x - c) <= 0.5 * self.slab_width
            if not sel.any():
                continue
            for q, v in enumerate((vx[sel], vy[sel])):
                idx = np.searchsorted(self.v_edges, v, side="right")  # 0: below, nb+1: above
                sums[q, k] = np.bincount(idx, minlength=nb + 2)[: nb + 2]
            a, bvy = vx[sel], vy[sel]
            mom[:, k] = (a.size, a.sum(), (a * a).sum(), (a ** 3).sum(), (bvy * bvy).sum(),
                         np.sqrt(a * a + bvy * bvy).sum())
        self.acc.add(frame.time, sums)
        self.moments.add(frame.time, mom)

    def merge(self, other: "VelocityHistogramObservable") -> "VelocityHistogramObservable":
        self.acc.merge(other.acc)
        self.moments.merge(other.moments)
        return self

    def results(self) -> dict[str, np.ndarray]:
        """Normalised densities P (shape (slabs, n_bins)) with errors, and edges.

        P is normalised over all samples of the slab (overflow included), so
        that sum(P * dv) + overflow fraction = 1.
        """
        s = self.acc.stacked()
        dv = np.diff(self.v_edges)
        out = {"v_edges": self.v_edges, "centres": self.centres, "slab_width": np.array(self.slab_width)}
        for q in ("vx", "vy"):
            counts = s[f"{q}_counts"]  # (blocks, slabs, nb+2)
            total = counts.sum(axis=2, keepdims=True)
            p, err = ratio_and_error(counts[:, :, 1:-1], np.broadcast_to(total, counts[:, :, 1:-1].shape))
            out[f"p_{q}"] = p / dv[None, :]
            out[f"p_{q}_err"] = err / dv[None, :]
            out[f"counts_{q}"] = counts.sum(axis=0)
        m = self.moments.stacked()
        for name in ("vx", "vx2", "vx3", "vy2", "speed"):
            out[f"mean_{name}"], out[f"mean_{name}_err"] = ratio_and_error(m[name], m["count"])
        return out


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
        from analysis.blocking import Blocking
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
            from analysis.blocking import combine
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
        from analysis.blocking import Blocking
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
        from analysis.blocking import combine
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
        from analysis.blocking import combine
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


#: Distance from the walls of the bulk region [d]: the density oscillates within ~3 d of a wall.
BULK_MARGIN = 3.0


@dataclass
class SceneSampler:
    """The observables a scene asks for, behind one interface for both engines.

    Engines call :meth:`sample` with a :class:`Frame` at every sample time of the
    sampling window and :meth:`add_flights` with completed free flights; the
    run directory is written from :meth:`profile_columns` and :meth:`histogram_arrays`.
    """

    profiles: ProfileObservable
    flights: FlightObservable | None
    histograms: VelocityHistogramObservable | None
    sample_interval: float = 1.0
    bulk: BulkObservable | None = None
    #: wall pressures per block (:class:`WallObservable`), fed by both engines
    walls: WallObservable | None = None
    #: collisional momentum transfer (:mod:`analysis.stress`), created by the first
    #: :meth:`add_collisional_transfer` of an engine that provides it
    stress: object = None

    @classmethod
    def for_scene(cls, scene, tag=None) -> "SceneSampler":
        run, meas, sysc = scene.run, scene.measure, scene.system
        t0 = run.equilibration_time
        block_time = run.sampling_time / run.blocks
        tag = run.seed if tag is None else tag
        profiles = ProfileObservable(sysc.length, sysc.width, meas.bins, block_time, t0, tag)
        flights = FlightObservable(sysc.length, meas.bins, block_time, t0, tag) if meas.mean_free_path else None
        hist = None
        if meas.velocity_histograms:
            v_max = meas.velocity_max * math.sqrt(scene.heated_wall.temperature)
            hist = VelocityHistogramObservable(sysc.length, [f * sysc.length for f in meas.histogram_positions],
                                               meas.histogram_width * sysc.length, v_max, meas.velocity_bins,
                                               block_time, t0, tag)
        bulk = BulkObservable(sysc.length, sysc.width, BULK_MARGIN, block_time, t0, tag)
        walls = WallObservable(sysc.length, sysc.width, tag)
        return cls(profiles, flights, hist, run.sample_interval, bulk=bulk, walls=walls)

    def sample(self, frame: Frame) -> None:
        self.profiles.update(frame)
        if self.bulk is not None:
            self._bulk_now = self.bulk.update(frame)
        if self.histograms is not None:
            self.histograms.update(frame)

    def add_flights(self, start_x: np.ndarray, lengths: np.ndarray, time) -> None:
        if self.flights is not None:
            self.flights.update_flights(start_x, lengths, time)

    def add_wall_momentum(self, time: float, duration: float, momenta, cumulative: bool = False) -> None:
        """Momenta received by (far wall, its middle half, side walls) in the interval ending at
        ``time`` (or, with ``cumulative``, since the start of the sampling window)."""
        walls = getattr(self, "walls", None)  # absent in checkpoints of older versions
        if walls is None:
            return
        bulk = getattr(self, "_bulk_now", (math.nan, math.nan))  # of the frame just sampled
        (walls.add_cumulative if cumulative else walls.add)(time, duration, momenta, bulk)

    def add_collisional_transfer(self, x_a: np.ndarray, x_b: np.ndarray, transfer: np.ndarray,
                                 time: float) -> None:
        """Collisions of the sampling window: centres' x and J |n_x| (see :mod:`analysis.stress`)."""
        self._stress().update(x_a, x_b, transfer, time)

    def add_collisional_stress_bins(self, sums: np.ndarray, time: float) -> None:
        """Collisional transfer binned by the engine over the interval ending at ``time``."""
        self._stress().update_binned(sums, time)

    def _stress(self):
        """The stress observable, created on first use with the profiles' bins and blocks."""
        if self.stress is None:
            from analysis.stress import CollisionalStressObservable
            p = self.profiles
            self.stress = CollisionalStressObservable(p.length, p.width, p.bins, p.acc.block_time,
                                                      p.acc.t_start, p.acc.tag)
        return self.stress

    def merge(self, other: "SceneSampler") -> "SceneSampler":
        self.profiles.merge(other.profiles)
        if self.bulk is not None and getattr(other, "bulk", None) is not None:
            self.bulk.merge(other.bulk)
        if getattr(self, "walls", None) is not None and getattr(other, "walls", None) is not None:
            self.walls.merge(other.walls)
        if other.stress is not None:
            if self.stress is None:
                self.stress = other.stress
            else:
                self.stress.merge(other.stress)
        if self.flights is not None and other.flights is not None:
            self.flights.merge(other.flights)
        if self.histograms is not None and other.histograms is not None:
            self.histograms.merge(other.histograms)
        return self

    def profile_columns(self) -> dict[str, np.ndarray]:
        """Columns of ``profiles.csv``; mean_free_path is NaN when it was not measured."""
        cols = self.profiles.results()
        if self.flights is not None and self.flights.acc.n_blocks:
            fl = self.flights.results()
            cols["mean_free_path"], cols["mean_free_path_err"] = fl["mean_free_path"], fl["mean_free_path_err"]
            cols["flights"] = fl["flights"]
        else:
            cols["mean_free_path"] = np.full(self.profiles.bins, np.nan)
            cols["mean_free_path_err"] = np.full(self.profiles.bins, np.nan)
        if self.stress is not None:
            cols.update(self.stress.pressure_columns(self.profiles.acc, self.sample_interval))
        return cols

    def scalars(self) -> dict[str, float]:
        """Scalar results for summary.json: the bulk density and temperature, the wall pressures'
        block errors."""
        out = {}
        bulk = getattr(self, "bulk", None)  # absent in checkpoints of older versions
        if bulk is not None and bulk.acc.n_blocks:
            out.update(bulk.results())
        walls = getattr(self, "walls", None)
        if walls is not None:
            out.update(walls.results())
        return out

    def histogram_arrays(self) -> dict[str, np.ndarray] | None:
        return None if self.histograms is None else self.histograms.results()
