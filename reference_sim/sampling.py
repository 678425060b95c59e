"""The stops of a run in compiled code: the event loop from stop to stop, and what each stop measures.

:func:`run_stops` advances the kernel (:func:`reference_sim.core.advance`) from one stop of
the schedule to the next and does, without returning to the interpreter, what most stops
ask for: a time-series row (into a buffer) and a sample.  A sample bins the disks, at their
positions at the stop's time, into the sums that :class:`granlmp.analysis.measure.sampler.SceneSampler`'s
observables add for a frame, straight into the sums of the frame's block: the profiles, the
velocity histograms and their moments, the bulk, and the collisional transfer since the
last sample; it also writes one row of the per-sample series (the bulk's disks and v^2, the
walls' momenta since the start of the sampling window).  Free flights are binned by the
block of their end time whenever the kernel returns.

It returns to the driver (``granlmp.reference.engine``) after a budget of events (signals,
progress, checkpoints), at a stop that needs the interpreter (the start of the sampling
window, a trajectory frame), when a buffer is full and at the end.  The driver then hands
the buffers' rows to the sampler (:meth:`StopLoop.take_timeseries`,
:meth:`StopLoop.take_series`) and, at the end or an interruption, the block sums
(:meth:`StopLoop.hand_over`).

The sums are those of the observables' ``update(frame)``: the profile sums and histogram
counts bit for bit (disks are visited in the order of the initial state, as a frame holds
them), the moments and the bulk's v^2 to round-off (numpy sums those pairwise).  Each block
is added to the sampler once, so an uninterrupted run's sums do not depend on how the run
was cut into calls.  Nothing here allocates (the kernels run without numba's reference
counting); with ``NUMBA_DISABLE_JIT=1`` it runs in the interpreter unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from reference_sim import core
from reference_sim.core import jit
from reference_sim.snapshot import SnapshotError, read_state, state_array

#: numba caches run_stops with core.advance compiled into it, keyed on a hash of this file alone: a change
#: of core's kernels must change this line too, or cached loops keep the old kernel (measured: the far wall)
KERNEL_REVISION = "z-order re-sort 2026-12"

# ----- indices ----------------------------------------------------------------------------
# float parameters ``sp``
S_LENGTH, S_WIDTH, S_BIN_SCALE, S_T0, S_BLOCK_TIME, S_MARGIN, S_HALF_SLAB = range(7)
N_SP = 7
# int parameters and counters ``si``
# (J_EVENT_LIMIT: the event count at which the loop returns, kept across the calls that
# refill the random numbers, so a call's budget of events does not restart at a refill)
J_N, J_BINS, J_BLOCKS, J_SLABS, J_VBINS, J_STOP, J_TS, J_ROWS, J_MAX_STOPS, J_EVENT_LIMIT = range(10)
N_SI = 10
#: columns of a time-series row (:data:`granlmp.rundir.TIMESERIES_COLUMNS`)
TS_COLUMNS = 6
#: columns of a series row: time, disks in the bulk, their sum of v^2, momenta of
#: (far wall, its middle half, side walls) since the start of the sampling window
SERIES_COLUMNS = 6
#: rows of each buffer (the loop returns when one is full)
BUFFER_ROWS = 4096

# return codes beside core's DONE, MAX_EVENTS, WATCHDOG, NEED_RANDOM
ALL_DONE, PYTHON_STOP, BUFFER_FULL, STOP_BUDGET = 10, 11, 12, 13
#: stop flags (granlmp.reference.engine.stop_schedule) done here; the others need the interpreter
COMPILED_FLAGS = 1 | 2
PYTHON_FLAGS = 4 | 8


# ----- compiled -------------------------------------------------------------------------
@jit
def clamp(i, n):
    """i clipped to [0, n)."""
    if i < 0:
        return 0
    if i >= n:
        return n - 1
    return i


@jit
def block_of(t, sp, si):
    """Block of time t: ceil((t - t0) / block_time - 1e-9) - 1, as granlmp.analysis.stats.block_sums does, in [0, blocks)."""
    return clamp(math.ceil((t - sp[S_T0]) / sp[S_BLOCK_TIME] - 1e-9) - 1, si[J_BLOCKS])


@jit
def bin_of(x, sp, si):
    """Profile bin of x: floor(x bins / L), clipped, as granlmp.analysis.stats.block_sums.bin_index."""
    return clamp(int(math.floor(x * sp[S_BIN_SCALE])), si[J_BINS])


@jit
def bin_flights(buf_x, buf_len, buf_t, cnt, sp, si, b_flights):
    """Move the kernel's completed flights into the sums of their end time's block."""
    for k in range(cnt[core.C_FLIGHTS]):
        b = block_of(buf_t[k], sp, si)
        q = bin_of(buf_x[k], sp, si)
        b_flights[b, 0, q] += 1.0
        b_flights[b, 1, q] += buf_len[k]
    cnt[core.C_FLIGHTS] = 0


@jit
def velocity_bin(v, v_edges):
    """numpy.searchsorted(v_edges, v, side="right"): 0 below the first edge, len(v_edges) at or above the last."""
    lo = 0
    hi = len(v_edges)
    while lo < hi:
        mid = (lo + hi) >> 1
        if v_edges[mid] <= v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit
def sample_frame(t, b, rx, ry, vx, vy, tloc, inv, sp, si, centres, v_edges, s_prof, s_hist, s_mom,
                 b_prof, b_hist, b_mom, b_bulk):
    """Bin the disks at time t into block b's sums; return (disks in the bulk, their sum of v^2).

    The frame's sums start from zero (as each ``update(frame)`` of the observables) and
    are then added to the block's.
    """
    bins = si[J_BINS]
    slabs = si[J_SLABS]
    nvb = si[J_VBINS] + 2
    for q in range(bins):
        s_prof[0, q] = 1.0
        for r in range(1, 10):
            s_prof[r, q] = 0.0
    for c in range(slabs):
        for r in range(6):
            s_mom[r, c] = 0.0
        for u in range(nvb):
            s_hist[0, c, u] = 0.0
            s_hist[1, c, u] = 0.0
    length = sp[S_LENGTH]
    width = sp[S_WIDTH]
    margin = sp[S_MARGIN]
    half = sp[S_HALF_SLAB]
    count = 0.0
    v2_bulk = 0.0
    for j in range(si[J_N]):
        k = inv[j]
        x = rx[k] + vx[k] * (t - tloc[k])
        y = ry[k] + vy[k] * (t - tloc[k])
        ux = vx[k]
        uy = vy[k]
        v2 = ux * ux + uy * uy
        q = bin_of(x, sp, si)
        s_prof[1, q] += 1.0
        s_prof[2, q] += ux * ux
        s_prof[3, q] += uy * uy
        s_prof[4, q] += math.sqrt(v2)
        s_prof[5, q] += ux
        if ux > 0.0:
            s_prof[6, q] += 1.0
            s_prof[7, q] += v2
        elif ux < 0.0:
            s_prof[8, q] += 1.0
            s_prof[9, q] += v2
        for c in range(slabs):
            if abs(x - centres[c]) <= half:
                s_hist[0, c, velocity_bin(ux, v_edges)] += 1.0
                s_hist[1, c, velocity_bin(uy, v_edges)] += 1.0
                s_mom[0, c] += 1.0
                s_mom[1, c] += ux
                s_mom[2, c] += ux * ux
                s_mom[3, c] += ux * ux * ux
                s_mom[4, c] += uy * uy
                s_mom[5, c] += math.sqrt(ux * ux + uy * uy)
        if x >= margin and x <= length - margin and y >= margin and y <= width - margin:
            count += 1.0
            v2_bulk += ux * ux
            v2_bulk += uy * uy
    for r in range(10):
        for q in range(bins):
            b_prof[b, r, q] += s_prof[r, q]
    for c in range(slabs):
        for r in range(6):
            b_mom[b, r, c] += s_mom[r, c]
        for u in range(nvb):
            b_hist[b, 0, c, u] += s_hist[0, c, u]
            b_hist[b, 1, c, u] += s_hist[1, c, u]
    b_bulk[b, 0] += 1.0
    b_bulk[b, 1] += count
    b_bulk[b, 2] += v2_bulk
    return count, v2_bulk


@jit
def stop_actions(flags, t, vx, vy, rx, ry, tloc, stress, acc, cnt, sp, si, inv, centres, v_edges,
                 s_prof, s_hist, s_mom, b_prof, b_hist, b_mom, b_bulk, b_stress, ts_rows, rows, w_mom):
    """The compiled part of a stop at time t (the kernel stopped there): bit 1 a time-series
    row, bit 2 a sample.  The caller makes sure the buffers have room."""
    if flags & 1:
        sx = 0.0
        sy = 0.0
        n = si[J_N]
        for j in range(n):
            k = inv[n + j]  # the simulation's sum_order
            sx += vx[k] * vx[k]
            sy += vy[k] * vy[k]
        ke = 0.5 * (sx + sy)
        r = si[J_TS]
        ts_rows[r, 0] = t
        ts_rows[r, 1] = ke / si[J_N]
        ts_rows[r, 2] = ke
        ts_rows[r, 3] = cnt[core.C_COLLISIONS]
        ts_rows[r, 4] = acc[core.A_INJECTED]
        ts_rows[r, 5] = acc[core.A_DISSIPATED]
        si[J_TS] = r + 1
    if flags & 2:
        b = block_of(t, sp, si)
        count, v2 = sample_frame(t, b, rx, ry, vx, vy, tloc, inv, sp, si, centres, v_edges, s_prof,
                                 s_hist, s_mom, b_prof, b_hist, b_mom, b_bulk)
        for q in range(si[J_BINS]):  # the collisional transfer since the last sample
            b_stress[b, q] += stress[q]
            stress[q] = 0.0
        r = si[J_ROWS]
        rows[r, 0] = t
        rows[r, 1] = count
        rows[r, 2] = v2
        rows[r, 3] = acc[core.A_MOM_FAR] - w_mom[0]
        rows[r, 4] = acc[core.A_MOM_FAR_MID] - w_mom[1]
        rows[r, 5] = acc[core.A_MOM_SIDE] - w_mom[2]
        si[J_ROWS] = r + 1


@jit
def run_stops(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount, cross_t, cross_dir,
              key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0, fl_y0, buf_x, buf_len, buf_t,
              stress, urand, acc, cnt, prm, iprm,
              times, flags, sp, si, inv, centres, v_edges, s_prof, s_hist, s_mom, b_prof, b_hist,
              b_mom, b_bulk, b_stress, b_flights, ts_rows, rows, w_mom):
    """Advance from stop ``si[J_STOP]`` on, doing each stop's compiled actions, until the event
    count reaches ``si[J_EVENT_LIMIT]`` (and for ``si[J_MAX_STOPS]`` stops, if > 0).

    Returns ALL_DONE (every stop done), PYTHON_STOP (the kernel is at stop ``si[J_STOP]``,
    whose flags need the interpreter; nothing of it is done yet), BUFFER_FULL, STOP_BUDGET,
    or the kernel's MAX_EVENTS, WATCHDOG, NEED_RANDOM.  The flights are binned on every
    return.
    """
    n_stops = len(times)
    limit = si[J_EVENT_LIMIT]
    stops_done = 0
    cap = len(rows)
    while si[J_STOP] < n_stops:
        s = si[J_STOP]
        t_stop = times[s]
        while True:
            code = core.advance(rx, ry, vx, vy, tloc, count, last_coll, coll_t, partner, pcount,
                                cross_t, cross_dir, key, tree, cx, cy, head, nxt, prv, fl_t0, fl_x0,
                                fl_y0, buf_x, buf_len, buf_t, stress, urand, acc, cnt, prm, iprm,
                                t_stop, limit - cnt[core.C_EVENTS])
            bin_flights(buf_x, buf_len, buf_t, cnt, sp, si, b_flights)
            if code != core.FLUSH_FLIGHTS:
                break
        if code != core.DONE:
            return code
        f = flags[s]
        if f & PYTHON_FLAGS:
            return PYTHON_STOP
        if ((f & 1) != 0 and si[J_TS] >= len(ts_rows)) or ((f & 2) != 0 and si[J_ROWS] >= cap):
            return BUFFER_FULL
        stop_actions(f, t_stop, vx, vy, rx, ry, tloc, stress, acc, cnt, sp, si, inv, centres, v_edges,
                     s_prof, s_hist, s_mom, b_prof, b_hist, b_mom, b_bulk, b_stress, ts_rows, rows, w_mom)
        si[J_STOP] = s + 1
        stops_done += 1
        if si[J_MAX_STOPS] > 0 and stops_done >= si[J_MAX_STOPS]:
            return STOP_BUDGET
        if cnt[core.C_EVENTS] >= limit:
            return core.MAX_EVENTS
    return ALL_DONE


# ----- the driver's side ----------------------------------------------------------------------
#: the block sums, in the order of :meth:`StopLoop.state` and of run_stops's arguments
BLOCK_SUMS = ("b_prof", "b_hist", "b_mom", "b_bulk", "b_stress", "b_flights")
_ORDER = ("times", "flags", "sp", "si", "inv", "centres", "v_edges", "s_prof", "s_hist", "s_mom",
          *BLOCK_SUMS, "ts_rows", "rows", "w_mom")
_STOP_ACTION_ORDER = ("sp", "si", "inv", "centres", "v_edges", "s_prof", "s_hist", "s_mom", "b_prof",
                      "b_hist", "b_mom", "b_bulk", "b_stress", "ts_rows", "rows", "w_mom")


class StopLoop:
    """The compiled stop loop of one run: its schedule, block sums and buffers.

    Parameters
    ----------
    sim : reference_sim.simulation.Simulation
    sampler : granlmp.analysis.measure.sampler.SceneSampler
        Of the scene; its observables' settings (bins, slabs, velocity edges, blocks) are
        the ones binned here.
    times, flags : ndarray, shape (S,)
        The stop schedule (``granlmp.reference.engine.stop_schedule``).
    stop_index : int
        The next stop to do.
    """

    STATE_VERSION = 1

    def __init__(self, sim, sampler, times: np.ndarray, flags: np.ndarray, stop_index: int = 0):
        self.sim = sim
        prof, hist, bulk = sampler.profiles, sampler.histograms, sampler.bulk
        acc = prof.acc
        self.blocks = sim.params.blocks
        self.block_time, self.t_start = acc.block_time, acc.t_start
        bins = prof.bins
        slabs = 0 if hist is None else len(hist.centres)
        nvb = 1 if hist is None else hist.n_bins
        sp = np.zeros(N_SP)
        sp[S_LENGTH], sp[S_WIDTH], sp[S_BIN_SCALE] = prof.length, prof.width, bins / prof.length
        sp[S_T0], sp[S_BLOCK_TIME] = acc.t_start, acc.block_time
        sp[S_MARGIN] = bulk.margin if bulk is not None else math.inf
        sp[S_HALF_SLAB] = 0.5 * hist.slab_width if hist is not None else 0.0
        si = np.zeros(N_SI, dtype=np.int64)
        si[J_N], si[J_BINS], si[J_BLOCKS], si[J_SLABS], si[J_VBINS] = sim.n, bins, self.blocks, slabs, nvb
        si[J_STOP] = stop_index
        nb = self.blocks
        self.arrays = {
            "times": np.asarray(times, dtype=float), "flags": np.asarray(flags, dtype=np.int64), "sp": sp, "si": si,
            "inv": sim.row_orders,  # the simulation's inverse_order and sum_order, kept current as it re-sorts
            "centres": np.zeros(max(slabs, 1)) if hist is None else hist.centres.astype(float),
            "v_edges": np.zeros(2) if hist is None else hist.v_edges.astype(float),
            "s_prof": np.zeros((10, bins)), "s_hist": np.zeros((2, max(slabs, 1), nvb + 2)),
            "s_mom": np.zeros((6, max(slabs, 1))),
            "b_prof": np.zeros((nb, 10, bins)), "b_hist": np.zeros((nb, 2, max(slabs, 1), nvb + 2)),
            "b_mom": np.zeros((nb, 6, max(slabs, 1))), "b_bulk": np.zeros((nb, 3)), "b_stress": np.zeros((nb, bins)),
            "b_flights": np.zeros((nb, 2, bins)),
            "ts_rows": np.zeros((BUFFER_ROWS, TS_COLUMNS)), "rows": np.zeros((BUFFER_ROWS, SERIES_COLUMNS)),
            "w_mom": np.zeros(3)}
        self._args = [self.arrays[k] for k in _ORDER]
        self._stop_args = [self.arrays[k] for k in _STOP_ACTION_ORDER]

    # ----- the loop -------------------------------------------------------------------------
    @property
    def stop_index(self) -> int:
        return int(self.arrays["si"][J_STOP])

    @stop_index.setter
    def stop_index(self, value: int) -> None:
        self.arrays["si"][J_STOP] = value

    def run(self, max_events: int, max_stops: int = 0) -> int:
        """Advance through the stops for at most ``max_events`` events (and ``max_stops`` stops, if > 0),
        however many times the random numbers are refilled on the way."""
        si = self.arrays["si"]
        si[J_MAX_STOPS] = max_stops
        si[J_EVENT_LIMIT] = int(self.sim.kernel_arrays()["cnt"][core.C_EVENTS]) + int(max_events)
        return self.sim.call(run_stops, *self._args)

    def warm_up(self) -> None:
        """Compile (or load from the cache) the loop and the stop actions, doing no event."""
        self.run(0)
        self.stop_actions(0, self.sim.time)

    def stop_actions(self, flags: int, t: float) -> None:
        """The compiled actions (COMPILED_FLAGS) of a stop at t that the driver does itself."""
        st = self.sim.kernel_arrays()
        si = self.arrays["si"]
        if (flags & 1 and si[J_TS] >= BUFFER_ROWS) or (flags & 2 and si[J_ROWS] >= BUFFER_ROWS):
            raise RuntimeError("stop_actions: a buffer is full; take its rows first")
        stop_actions(int(flags & COMPILED_FLAGS), float(t), st["vx"], st["vy"], st["rx"], st["ry"], st["tloc"],
                     st["stress"], st["acc"], st["cnt"], *self._stop_args)

    def set_window(self, momenta) -> None:
        """The walls' momenta (far wall, its middle half, side walls) at the start of the sampling window."""
        self.arrays["w_mom"][:] = momenta

    # ----- what the driver takes --------------------------------------------------------------
    def _take(self, name: str, index: int) -> np.ndarray:
        si = self.arrays["si"]
        out = self.arrays[name][:si[index]].copy()
        si[index] = 0
        return out

    def take_timeseries(self) -> np.ndarray:
        """Time-series rows since the last call, shape (k, 6): the columns of timeseries.csv."""
        return self._take("ts_rows", J_TS)

    def take_series(self) -> np.ndarray:
        """Series rows since the last call, shape (k, 6): time, disks in the bulk, their sum of
        v^2, the walls' momenta since the start of the sampling window."""
        return self._take("rows", J_ROWS)

    def feed_series(self, sampler, sample_interval: float) -> None:
        """The series rows since the last call to ``sampler`` (:meth:`SceneSampler.add_series`)."""
        rows = self.take_series()
        if len(rows):
            sampler.add_series(rows[:, 0], sample_interval, rows[:, 1], rows[:, 2], rows[:, 3:6], cumulative=True)

    def hand_over(self, sampler, keep: bool = False) -> None:
        """Add every block's sums to ``sampler`` (:meth:`SceneSampler.add_binned`) and zero them,
        or, with ``keep``, leave them here: an interrupted run writes its outputs from a copy of
        the sampler and checkpoints the sums unmerged, so that a resumed run adds each block's
        samples in the same order as the uninterrupted run (bit-identical profiles)."""
        a = self.arrays
        slabs = int(a["si"][J_SLABS])
        for b in range(self.blocks):
            sampled, flown = a["b_prof"][b, 0, 0] > 0, a["b_flights"][b, 0].sum() > 0
            if not (sampled or flown):
                continue
            hist = (a["b_hist"][b, :, :slabs], a["b_mom"][b, :, :slabs]) if slabs and sampled else None
            sampler.add_binned(self.t_start + (b + 0.5) * self.block_time,  # a time inside block b
                               a["b_prof"][b] if sampled else None, histograms=hist,
                               bulk=a["b_bulk"][b][:, None] if sampled else None,
                               flights=a["b_flights"][b] if flown else None,
                               stress=a["b_stress"][b] if sampled else None)
        if keep:
            return
        for name in BLOCK_SUMS:
            a[name][:] = 0.0

    # ----- state ------------------------------------------------------------------------------
    def state(self) -> dict:
        """Plain-data state: the block sums not yet handed over and the walls' momenta at the
        start of the window (the buffers are taken before every checkpoint)."""
        si = self.arrays["si"]
        if si[J_TS] or si[J_ROWS]:
            raise RuntimeError("StopLoop.state: take the buffers' rows first")
        return {"version": self.STATE_VERSION, **{k: self.arrays[k].copy() for k in (*BLOCK_SUMS, "w_mom")}}

    def restore(self, state: dict) -> None:
        """The block sums and window momenta of :meth:`state`, checked against this run's sizes;
        SnapshotError (:mod:`reference_sim.snapshot`) if they do not fit."""
        kind = "StopLoop"
        read_state(state, kind, self.STATE_VERSION, dict.fromkeys((*BLOCK_SUMS, "w_mom"), np.ndarray))
        restored = {k: state_array(state, kind, k, float, self.arrays[k].shape) for k in (*BLOCK_SUMS, "w_mom")}
        for k, value in restored.items():
            if not np.isfinite(value).all():
                bad = int(np.flatnonzero(~np.isfinite(value.ravel()))[0])
                raise SnapshotError(f"{kind} state: key {k!r} holds {float(value.flat[bad])!r} at flat [{bad}]; "
                                    "allowed finite sums")
            if k in ("b_bulk", "b_flights") and (value < 0).any():  # counts, v^2 and flight lengths
                raise SnapshotError(f"{kind} state: key {k!r} holds a negative sum of counts or squares; "
                                    "allowed >= 0")
        for k, value in restored.items():
            self.arrays[k][...] = value
