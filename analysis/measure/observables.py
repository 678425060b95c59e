"""Streaming observables of the profiles, free flights and velocity distributions.

Each keeps block sums (:mod:`granlmp.analysis.stats.block_sums`), so memory is bounded by blocks x
bins however long the run, and error bars come from the scatter between blocks.
The scalars of the whole box (bulk density and temperature, wall pressures) are
in :mod:`granlmp.analysis.measure.walls`; :class:`granlmp.analysis.measure.sampler.SceneSampler` holds the ones a
scene asks for.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from granlmp.analysis.measure.bins import bin_edges, bin_index, reachable_fraction
from granlmp.analysis.stats.block_sums import BinnedState, BlockAccumulator, ratio_and_error
from granlmp.analysis.measure.state import StateError, read_state, state_array
from granlmp.analysis.theory.constants import RHO_CLOSE
from granlmp.analysis.theory.eos import pressgen_compressibility
from granlmp.analysis.measure.frames import Frame


class ProfileObservable(BinnedState):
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
    tag : int or str

    Its state (:class:`~granlmp.analysis.stats.block_sums.BinnedState`): ``length``, ``width``, ``bins``, ``acc``.
    """

    SETTINGS = {"length": float, "width": float, "bins": int}
    QUANTITIES = ("frames", "count", "vx2", "vy2", "speed", "vx", "count_plus", "v2_plus",
                  "count_minus", "v2_minus")

    def __init__(self, length: float, width: float, bins: int, block_time: float,
                 t_start: float = 0.0, tag=0):
        self.length, self.width, self.bins = float(length), float(width), int(bins)
        self.edges = bin_edges(self.length, self.bins)
        self.acc = BlockAccumulator(self.QUANTITIES, (self.bins,), block_time, t_start, tag)

    def update(self, frame: Frame) -> None:
        self.update_binned(self.binned(frame), frame.time)

    def binned(self, frame: Frame) -> np.ndarray:
        """The sums of one frame per bin, shape (len(QUANTITIES), bins): what :meth:`update` adds."""
        x = frame.positions[:, 0]
        vx, vy = frame.velocities[:, 0], frame.velocities[:, 1]
        idx = bin_index(x, self.length, self.bins)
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
        return sums

    def update_binned(self, sums: np.ndarray, time: float) -> None:
        """Add sums already binned by an engine, of one frame or of several of one block.

        Parameters
        ----------
        sums : ndarray, shape (len(QUANTITIES), bins)
            Per bin: frames, disks, sum v_x^2, sum v_y^2, sum |v|, sum v_x, disks and sum v^2
            with v_x > 0, the same with v_x < 0 (as :meth:`binned`).
        time : float [time]
            A time in the block the frames belong to.
        """
        self.acc.update(time, _checked(sums, (len(self.QUANTITIES), self.bins), "profile"))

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


def _checked(sums, shape: tuple, what: str) -> np.ndarray:
    """``sums`` as a float array of ``shape``; ValueError naming ``what`` otherwise."""
    sums = np.asarray(sums, dtype=float)
    if sums.shape != shape:
        raise ValueError(f"binned {what} sums have shape {sums.shape}, expected {shape}")
    return sums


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
    return rho * np.asarray(temperature, dtype=float) * pressgen_compressibility(rho / RHO_CLOSE)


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


class FlightObservable(BinnedState):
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

    Its state (:class:`~granlmp.analysis.stats.block_sums.BinnedState`): ``length``, ``bins``, ``acc``.
    """

    SETTINGS = {"length": float, "bins": int}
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
            idx = bin_index(start_x[sel], self.length, self.bins)
            sums = np.stack([np.bincount(idx, minlength=self.bins).astype(float),
                             np.bincount(idx, lengths[sel], minlength=self.bins)])
            self.acc.update(t, sums)

    def update_binned(self, sums: np.ndarray, time: float) -> None:
        """Add flights already binned by an engine, all ending in the block of ``time``.

        Parameters
        ----------
        sums : ndarray, shape (2, bins)
            Per bin of the start x: the number of flights and the sum of their lengths [length].
        time : float [time]
        """
        self.acc.update(time, _checked(sums, (2, self.bins), "flight"))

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

    STATE_VERSION = 1
    QUANTITIES = ("vx_counts", "vy_counts")
    MOMENTS = ("count", "vx", "vx2", "vx3", "vy2", "speed")

    def __init__(self, length: float, centres, slab_width: float, v_max: float, n_bins: int,
                 block_time: float, t_start: float = 0.0, tag=0):
        self.length = float(length)
        self.centres = np.asarray(centres, dtype=float)
        self.slab_width = float(slab_width)
        self.v_max, self.n_bins = float(v_max), int(n_bins)
        self.v_edges = np.linspace(-self.v_max, self.v_max, self.n_bins + 1)
        # outer columns count the overflow below -v_max and above v_max
        self.acc = BlockAccumulator(self.QUANTITIES, (len(self.centres), n_bins + 2),
                                    block_time, t_start, tag)
        self.moments = BlockAccumulator(self.MOMENTS,
                                        (len(self.centres),), block_time, t_start, tag)

    def update(self, frame: Frame) -> None:
        self.update_binned(*self.binned(frame), frame.time)

    def binned(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """The histograms and moments of one frame (what :meth:`update` adds): counts, shape
        (2, slabs, n_bins + 2), and moments, shape (len(MOMENTS), slabs)."""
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
        return sums, mom

    def update_binned(self, counts: np.ndarray, moments: np.ndarray, time: float) -> None:
        """Add histograms and moments already binned by an engine (as :meth:`binned`, summed
        over the frames of one block).

        Parameters
        ----------
        counts : ndarray, shape (2, slabs, n_bins + 2)
            Counts of v_x and v_y per slab and velocity bin; columns 0 and n_bins + 1 count
            the values below -v_max and at or above v_max.
        moments : ndarray, shape (len(MOMENTS), slabs)
            Per slab: disks, sum v_x, sum v_x^2, sum v_x^3, sum v_y^2, sum |v|.
        time : float [time]
        """
        slabs = len(self.centres)
        self.acc.update(time, _checked(counts, (2, slabs, self.n_bins + 2), "histogram"))
        self.moments.update(time, _checked(moments, (len(self.MOMENTS), slabs), "moment"))

    def merge(self, other: "VelocityHistogramObservable") -> "VelocityHistogramObservable":
        self.acc.merge(other.acc)
        self.moments.merge(other.moments)
        return self

    def state(self) -> dict:
        """Plain-data state: ``length``, ``centres`` (array), ``slab_width``, ``v_max``,
        ``n_bins``, and the block sums ``acc`` (histograms) and ``moments``."""
        return {"version": self.STATE_VERSION, "length": self.length, "centres": self.centres.copy(),
                "slab_width": self.slab_width, "v_max": self.v_max, "n_bins": self.n_bins,
                "acc": self.acc.state(), "moments": self.moments.state()}

    @classmethod
    def from_state(cls, state: dict) -> "VelocityHistogramObservable":
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {
            "length": float, "centres": np.ndarray, "slab_width": float, "v_max": float, "n_bins": int,
            "acc": dict, "moments": dict})
        centres = state_array(state, kind, "centres", float, (None,))
        slabs = len(centres)
        acc = BlockAccumulator.from_state(state["acc"], cls.QUANTITIES, (slabs, state["n_bins"] + 2))
        moments = BlockAccumulator.from_state(state["moments"], cls.MOMENTS, (slabs,))
        if (moments.block_time, moments.t_start, moments.tag) != (acc.block_time, acc.t_start, acc.tag):
            raise StateError(f"{kind} state: keys 'acc' and 'moments' have different blocks")
        self = cls(state["length"], centres, state["slab_width"], state["v_max"], state["n_bins"],
                   acc.block_time, acc.t_start, acc.tag)
        self.acc, self.moments = acc, moments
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
