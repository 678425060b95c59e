"""The state of one event-driven run and the calls into the kernels of :mod:`reference_sim.core`.

:class:`Simulation` owns every array the kernels use, the engine's random
stream and the cumulative counters.  It knows nothing about files or scenes: it
takes plain parameters (:class:`reference_sim.params.EngineParams`), and the run
driver (``granlmp.reference.engine``) decides when to stop, sample and write.

With ``NUMBA_DISABLE_JIT=1`` the same kernels run in the interpreter; the
state is then held in Python lists, which the interpreter indexes faster than
numpy arrays.  :meth:`Simulation.snapshot` returns plain numpy arrays either way.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from reference_sim import core
from reference_sim.params import EngineParams
from reference_sim.snapshot import SnapshotError, check_state, read_state, state_array

#: Approach-velocity tolerance, in units of sqrt(T_w): a pair is predicted to
#: collide only if dr . dv < -APPROACH_TOLERANCE sqrt(T_w).  Round-off in b is of
#: order 1e-16 |dr| |dv| plus 1e-16 |r| |dv| from the lazy positions (|r| <= 2000
#: in the largest boxes), so ~1e-13; 1e-10 stays well above it while an
#: approach slower than 1e-10 can only build an overlap of 1e-10 per unit time.
APPROACH_TOLERANCE = 1.0e-10
#: Uniform random numbers drawn per refill of the kernel's buffer.
RANDOM_BLOCK = 1 << 14
#: Capacity of the flight buffer (flushed to the sampler when full).
FLIGHT_BUFFER = 1 << 16

JIT_ENABLED = not numba.config.DISABLE_JIT
#: Version of :meth:`Simulation.snapshot`'s layout.
SNAPSHOT_VERSION = 2  # 1 held the tournament tree

_FLOAT_STATE = ("rx", "ry", "vx", "vy", "tloc", "last_coll", "coll_t", "cross_t", "key",
                "fl_t0", "fl_x0", "fl_y0")
_INT_STATE = ("count", "partner", "pcount", "cross_dir", "tree", "cx", "cy", "head", "nxt", "prv")
_FLIGHT_BUFFERS = ("buf_x", "buf_len", "buf_t")
_KERNEL_ORDER = ("rx", "ry", "vx", "vy", "tloc", "count", "last_coll", "coll_t", "partner",
                 "pcount", "cross_t", "cross_dir", "key", "tree", "cx", "cy", "head", "nxt",
                 "prv", "fl_t0", "fl_x0", "fl_y0", "buf_x", "buf_len", "buf_t", "stress", "urand", "acc",
                 "cnt", "prm", "iprm")
#: derived from the rest and rebuilt on restore: the tournament tree of the event calendar
#: (leaf i's key is min(coll_t[i], cross_t[i]); every update replays the matches a full
#: build plays, so a rebuilt tree is the stored one bit for bit)
_REBUILT = ("key", "tree")
#: the arrays of a snapshot, in order (flights are flushed before a checkpoint)
_SNAPSHOT_ORDER = tuple(k for k in _KERNEL_ORDER if k not in _FLIGHT_BUFFERS + _REBUILT)
#: Tolerance [length] of a restored state's geometry: a centre this far outside the box or
#: its cell, or two disks overlapping by this much, is refused.  A run's own round-off
#: overlaps are below 1e-9 (APPROACH_TOLERANCE per unit time at most); 1e-6 keeps clear of them.
RESTORE_TOLERANCE = 1.0e-6

_INIT_ORDER = ("rx", "ry", "vx", "vy", "tloc", "count", "coll_t", "partner", "pcount", "cross_t",
               "cross_dir", "key", "tree", "cx", "cy", "head", "nxt", "prv", "prm", "iprm")


def _one_block(st: dict) -> dict:
    """The same arrays as views of one allocation (all are 8-byte types).

    One block of tens of MB is backed by transparent huge pages on the benchmark
    machine (THP ``madvise``): numpy itself asks for them for any array of 4 MB or
    more (AnonHugePages grows with the block), which is why an explicitly madvise'd
    mapping, measured, made no difference (docs/reference_engine.md).
    """
    names = [k for k in st if k != "urand"]  # urand is replaced at every refill
    total = sum(st[k].size for k in names)
    block = np.empty(total, dtype=np.float64)
    out, start = dict(st), 0
    for k in names:
        a = st[k]
        view = block[start:start + a.size]
        if a.dtype == np.int64:
            view = view.view(np.int64)
        view[:] = a
        out[k] = view
        start += a.size
    return out


#: Target mean number of disks per cell: cells are max(1, sqrt(CELL_OCCUPANCY / n))
#: wide at mean number density n, at most MAX_CELL_WIDTH.  Measured optimum: at area
#: fraction 0.3, width 1 (1.48 M collisions/s; 1.5 d: 1.06 M, 2 d: 0.93 M); in the
#: paper's dilute box (1500 disks, 1330 x 88, area fraction 0.01, r = 0.95, steady
#: state) width 6 (0.51 M per CPU s; 1 d: 0.16 M, 3 d: 0.34 M, 10 d: 0.40 M), where
#: width-1 cells cost ~55 crossings per collision.  Both are ~0.4 disks per cell.
CELL_OCCUPANCY = 0.4
MAX_CELL_WIDTH = 8.0


def cell_width(number_density: float) -> float:
    """Target cell width [length] for a mean number density [1/length^2]."""
    if number_density <= 0:
        return MAX_CELL_WIDTH
    return max(1.0, min(MAX_CELL_WIDTH, math.sqrt(CELL_OCCUPANCY / number_density)))


def cell_grid(extent: float, width: float = 1.0) -> tuple[int, float]:
    """Cells along one side: as many as fit with width >= ``width`` (>= 1 d), i.e. floor(extent / width).

    Returns (number of cells, cell width [length]).
    """
    n = max(1, int(math.floor(extent / max(width, 1.0))))
    return n, extent / n


#: From RESORT_MIN_N disks on, the stored disks are re-sorted along the Z-order curve of their
#: cells every RESORT_PER_DISK collisions per disk, so that neighbours stay near in memory as the
#: gas mixes.  Measured (elastic gas, area fraction 0.3, interleaved rounds, collisions per CPU s):
#: at N = 1e5, 1.16x the starting order left to decay (median of 5 rounds, each 1.05-1.24x); at
#: N = 1e3 and 1e4, 0.96x and 1.02x, within the machine's noise, hence the threshold.
RESORT_PER_DISK = 3.0
RESORT_MIN_N = 20_000
#: the per-disk arrays a re-sort permutes (partner's values are disk indices, remapped too)
_PER_DISK = ("rx", "ry", "vx", "vy", "tloc", "count", "last_coll", "coll_t", "partner", "pcount",
             "cross_t", "cross_dir", "cx", "cy", "fl_t0", "fl_x0", "fl_y0")


def morton_code(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Z-order (Morton) code of cell coordinates 0 <= g < 2^31: their bits interleaved, as uint64."""
    def spread(v):
        v = np.asarray(v).astype(np.uint64)
        for shift, mask in ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF), (4, 0x0F0F0F0F0F0F0F0F),
                            (2, 0x3333333333333333), (1, 0x5555555555555555)):
            v = (v | (v << np.uint64(shift))) & np.uint64(mask)
        return v
    return spread(gx) | (spread(gy) << np.uint64(1))


class Simulation:
    """Disks, cells, event queue and counters of one run.

    Parameters
    ----------
    params : EngineParams
    positions, velocities : ndarray, shape (N, 2)
        State at time ``time`` [length], [length/time].
    time : float [time]
    rng : numpy.random.Generator, optional
        The engine's stream (wall re-emission), used as given; default a copy of ``params.rng``.
    debug_overlaps : bool
        Check every event for overlaps (O(N) per event); the largest is :attr:`max_overlap`.
    """

    def __init__(self, params: EngineParams, positions: np.ndarray, velocities: np.ndarray,
                 time: float = 0.0, rng: np.random.Generator | None = None,
                 debug_overlaps: bool = False):
        if not isinstance(params, EngineParams):
            raise TypeError(f"Simulation takes EngineParams, got {type(params).__name__}")
        s = params
        n = s.n_particles
        if positions.shape != (n, 2) or velocities.shape != (n, 2):
            raise ValueError(f"positions and velocities must have shape ({n}, 2)")
        self.params = params
        self.n = n
        self.rng = rng if rng is not None else params.new_rng()
        self.grid, (cell_x, cell_y), prm, iprm = _parameters(s, debug_overlaps)
        nx, ny = self.grid
        m = int(iprm[core.I_TREE])
        # Disks are stored in the order of their starting cells (row-major), so that
        # neighbours in space are neighbours in memory: at N = 1e5 a random order leaves
        # every pair search to miss the cache.  ``order[k]`` is the disk stored at k.
        gx = np.minimum((positions[:, 0] / cell_x).astype(np.int64), nx - 1)
        gy = np.minimum((positions[:, 1] / cell_y).astype(np.int64), ny - 1)
        self.order = np.lexsort((gy, gx))
        positions, velocities = positions[self.order], velocities[self.order]
        st: dict[str, np.ndarray] = {}
        for name in _FLOAT_STATE:
            st[name] = np.zeros(2 * m if name == "key" else n)  # key: the tree's nodes
        for name in _INT_STATE:
            size = {"tree": 2 * m, "head": nx * ny}.get(name, n)
            st[name] = np.zeros(size, dtype=np.int64)
        st["rx"][:] = positions[:, 0]
        st["ry"][:] = positions[:, 1]
        st["vx"][:] = velocities[:, 0]
        st["vy"][:] = velocities[:, 1]
        st["tloc"][:] = time
        st["last_coll"][:] = -math.inf
        st["fl_t0"][:] = -1.0  # no flight open before a disk's first collision
        st["buf_x"] = np.zeros(FLIGHT_BUFFER)
        st["buf_len"] = np.zeros(FLIGHT_BUFFER)
        st["buf_t"] = np.zeros(FLIGHT_BUFFER)
        # collisional momentum transfer per profile bin since the last take_stress()
        st["stress"] = np.zeros(s.bins)
        st["urand"] = self._draw(RANDOM_BLOCK)
        acc = np.zeros(core.N_ACC)
        acc[core.A_TIME] = time
        acc[core.A_WD_T0] = time
        st.update(acc=acc, cnt=np.zeros(core.N_CNT, dtype=np.int64), prm=prm, iprm=iprm)
        self._state = self._containers(_one_block(st))
        core.initialise(*[self._state[k] for k in _INIT_ORDER], float(time))
        self._order_setup()

    # ----- containers ---------------------------------------------------------
    @staticmethod
    def _containers(st: dict) -> dict:
        """numpy arrays when compiled; Python lists in the interpreter (same values)."""
        if JIT_ENABLED:
            return st
        return {k: v.tolist() for k, v in st.items()}

    def _array(self, name: str) -> np.ndarray:
        v = self._state[name]
        return v if isinstance(v, np.ndarray) else np.asarray(v)

    def _draw(self, k: int) -> np.ndarray:
        """k uniforms in (0, 1] from the engine's stream."""
        return 1.0 - self.rng.random(k)

    # ----- storage order --------------------------------------------------------
    def _order_setup(self) -> None:
        """The storage rows in two orders and the re-sort schedule.

        ``row_orders`` (2N): ``inverse_order`` (its first half: the storage row of each disk of the
        initial state) and ``sum_order`` (its second half: the rows in the order sums over the disks
        add them; the storage order of a run that never re-sorts, so its sums are as before, the
        initial state's order in one that does, so its sums do not depend on when it re-sorted).
        """
        n = self.n
        self.resort_period = int(RESORT_PER_DISK * n) if n >= RESORT_MIN_N else 0
        self.row_orders = np.empty(2 * n, dtype=np.int64)
        self.inverse_order, self.sum_order = self.row_orders[:n], self.row_orders[n:]
        self.inverse_order[self.order] = np.arange(n)
        self.sum_order[:] = self.inverse_order if self.resort_period else np.arange(n)
        self._sorted_at = int(self._state["cnt"][core.C_COLLISIONS])

    def _resort_if_due(self) -> None:
        if self.resort_period and int(self._state["cnt"][core.C_COLLISIONS]) - self._sorted_at >= self.resort_period:
            self.resort()

    def resort(self, perm: np.ndarray | None = None) -> np.ndarray:
        """Store the disks in the Z-order of their cells (or in ``perm``: new row k holds old row
        perm[k]); return the permutation.  Only storage changes: every pending event, clock and
        counter moves with its disk, partners are renumbered, the cell lists and the tree are
        rebuilt, and ``order``/``inverse_order`` follow, so the trajectory is the same."""
        st, n = self._state, self.n
        if perm is None:
            perm = np.argsort(morton_code(np.asarray(st["cx"]), np.asarray(st["cy"])), kind="stable")
        perm = np.asarray(perm, dtype=np.int64)
        inv = np.empty(n, dtype=np.int64)
        inv[perm] = np.arange(n)
        for k in _PER_DISK:
            moved = np.asarray(st[k])[perm]
            if k == "partner":
                moved = np.where(moved >= 0, inv[np.maximum(moved, 0)], moved)
            st[k][:] = moved if JIT_ENABLED else moved.tolist()
        core.rebuild_order(st["cx"], st["cy"], st["head"], st["nxt"], st["prv"], st["key"], st["tree"],
                           st["coll_t"], st["cross_t"], n, int(st["iprm"][core.I_TREE]), self.grid[1])
        self.order = self.order[perm]
        self.inverse_order[self.order] = np.arange(n)
        self.sum_order[:] = self.inverse_order if self.resort_period else inv[self.sum_order]
        self._sorted_at = int(st["cnt"][core.C_COLLISIONS])
        return perm

    # ----- kernel -------------------------------------------------------------
    def advance(self, t_stop: float, max_events: int) -> int:
        """Run the kernel for at most ``max_events`` events, however many refills of the random numbers
        that takes; return DONE, MAX_EVENTS, WATCHDOG or FLUSH_FLIGHTS."""
        self._resort_if_due()
        st = self._state
        limit = int(st["cnt"][core.C_EVENTS]) + int(max_events)
        while True:
            with np.errstate(all="ignore"):
                code = core.advance(*[st[k] for k in _KERNEL_ORDER], float(t_stop),
                                    limit - int(st["cnt"][core.C_EVENTS]))
            if code != core.NEED_RANDOM:
                return code
            self._refill()

    def call(self, kernel, *extra) -> int:
        """``kernel(*arrays, *extra)``: a compiled function of the kernel's arrays (in the order of
        :func:`reference_sim.core.advance`) and more; refill randoms itself while it returns
        NEED_RANDOM, and return its code."""
        self._resort_if_due()
        st = self._state
        args = [st[k] for k in _KERNEL_ORDER]
        while True:
            with np.errstate(all="ignore"):
                code = kernel(*args, *extra)
            if code != core.NEED_RANDOM:
                return code
            self._refill()
            args[_KERNEL_ORDER.index("urand")] = st["urand"]

    def kernel_arrays(self) -> dict:
        """The kernel's arrays by name (numpy arrays when compiled, lists in the interpreter): the
        same objects the kernels change."""
        return self._state

    def _refill(self) -> None:
        """Keep the unread uniforms, append fresh ones: the stream is read in order, whatever the chunking."""
        st = self._state
        used = int(st["cnt"][core.C_RNG])
        rest = np.asarray(st["urand"][used:], dtype=float)
        fresh = np.concatenate([rest, self._draw(RANDOM_BLOCK)])
        st["urand"] = fresh if JIT_ENABLED else fresh.tolist()
        st["cnt"][core.C_RNG] = 0

    def take_flights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Completed flights since the last call: start x [length], length [length], end time [time]."""
        st = self._state
        k = int(st["cnt"][core.C_FLIGHTS])
        out = tuple(np.array(st[name][:k], dtype=float) for name in ("buf_x", "buf_len", "buf_t"))
        st["cnt"][core.C_FLIGHTS] = 0
        return out

    def take_stress(self) -> np.ndarray:
        """Collisional transfer per bin since the last call (J |n_x| times overlap) [momentum length]."""
        st = self._state
        out = np.array(st["stress"], dtype=float)
        for k in range(len(out)):
            st["stress"][k] = 0.0
        return out

    # ----- observation --------------------------------------------------------
    @property
    def debug_overlaps(self) -> bool:
        """Whether every event is checked for overlaps."""
        return bool(self._state["iprm"][core.I_DEBUG])

    @property
    def time(self) -> float:
        """Time of the last processed event [time]."""
        return float(self._state["acc"][core.A_TIME])

    def positions_at(self, t: float) -> np.ndarray:
        """All disk centres at time t (no later than the next event) [length], shape (N, 2).

        In the order of the initial state (disk k of ``initial_state`` is row k).
        """
        tl = self._array("tloc")
        out = np.empty((self.n, 2))
        out[self.order, 0] = self._array("rx") + self._array("vx") * (t - tl)
        out[self.order, 1] = self._array("ry") + self._array("vy") * (t - tl)
        return out

    def velocities(self) -> np.ndarray:
        """[length/time], shape (N, 2), in the order of the initial state."""
        out = np.empty((self.n, 2))
        out[self.order, 0] = self._array("vx")
        out[self.order, 1] = self._array("vy")
        return out

    def state_bytes(self) -> tuple[int, int]:
        """Memory of the event loop's state [bytes]: (arrays that grow with N, fixed buffers).

        The first is what the kernels read at random (disks, cells, tree); the second
        (random numbers, flight buffer, counters) is read and written in order.
        """
        grow = fixed = 0
        for name, v in self._state.items():
            nbytes = np.asarray(v).nbytes
            if name in _FLOAT_STATE or name in _INT_STATE:
                grow += nbytes
            else:
                fixed += nbytes
        return grow, fixed

    def kinetic_energy(self) -> float:
        """sum v^2 / 2 [energy], the disks added in ``sum_order``."""
        vx, vy = self._array("vx")[self.sum_order], self._array("vy")[self.sum_order]
        return 0.5 * float(np.dot(vx, vx) + np.dot(vy, vy))

    def counters(self) -> dict:
        """Cumulative counters since t = 0."""
        a, c = self._array("acc"), self._array("cnt")
        return {"events": int(c[core.C_EVENTS]), "collisions": int(c[core.C_COLLISIONS]),
                "tc_collisions": int(c[core.C_TC]), "heated_wall_hits": int(c[core.C_HEATED_HITS]),
                "far_wall_hits": int(c[core.C_FAR_HITS]), "side_wall_hits": int(c[core.C_SIDE_HITS]),
                "stale_events": int(c[core.C_STALE]), "cell_crossings": int(c[core.C_CROSSINGS]),
                "watchdog_streak": int(c[core.C_WD_STREAK]),
                "energy_injected": float(a[core.A_INJECTED]), "energy_dissipated": float(a[core.A_DISSIPATED]),
                "momentum_far_wall": float(a[core.A_MOM_FAR]), "momentum_side_walls": float(a[core.A_MOM_SIDE]),
                "momentum_heated_wall": float(a[core.A_MOM_HEATED]),
                "momentum_far_wall_mid": float(a[core.A_MOM_FAR_MID]),
                "momentum_side_walls_mid": float(a[core.A_MOM_SIDE_MID]),
                "energy_far_wall": float(a[core.A_FAR_EXCHANGED]),
                "max_overlap": float(a[core.A_MAX_OVERLAP])}

    # ----- checkpoint ---------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything needed to continue exactly, as plain data (checked by :mod:`reference_sim.snapshot`).

        ``version``; ``arrays``: the kernels' arrays by name (the flight buffers, flushed
        before a checkpoint, are left out); ``rng_state``: the engine generator's
        ``bit_generator.state`` with its ints as decimal strings (PCG64's exceed 64 bits);
        ``grid``: [nx, ny]; ``order``: the stored order of the disks, shape (N,).
        """
        arrays = {k: np.array(self._state[k]) for k in _SNAPSHOT_ORDER}
        return {"version": SNAPSHOT_VERSION, "arrays": arrays,
                "rng_state": _ints_as_strings(self.rng.bit_generator.state),
                "grid": [int(g) for g in self.grid], "order": self.order.copy()}

    @classmethod
    def restore(cls, params: EngineParams, snap: dict) -> "Simulation":
        """The simulation of :meth:`snapshot`, rebuilt and checked before any kernel sees it.

        The physics is the scene's: ``prm``/``iprm`` and the grid are computed from
        ``params`` and a snapshot whose stored ones differ is refused.  The tournament tree is
        rebuilt; every index array is checked against its bounds (the kernels index without
        checks), the cell lists walked (each disk once, in its own cell), the state checked
        (finite, centres inside the box and their cells, no overlap, pending events not before
        the time: :data:`RESTORE_TOLERANCE`).  SnapshotError (a ValueError, one line naming the
        key and the bound) for anything else, or a snapshot of another version or sizes.
        """
        kind = "Simulation"
        read_state(snap, kind, SNAPSHOT_VERSION, {"arrays": dict, "rng_state": dict, "grid": list,
                                                  "order": np.ndarray})
        self = cls.__new__(cls)
        self.params = params
        self.n = n = params.n_particles
        if len(snap["grid"]) != 2 or not all(isinstance(g, int) and g > 0 for g in snap["grid"]):
            raise SnapshotError(f"{kind} state: key 'grid' must be a list of 2 ints > 0")
        self.order = state_array(snap, kind, "order", np.int64, (n,))
        self.grid, _, prm, iprm = _parameters(params, False)
        if tuple(snap["grid"]) != self.grid:
            raise SnapshotError(f"{kind} state: key 'grid' is {snap['grid']}, the scene's cells are "
                                f"{list(self.grid)}")
        if not np.array_equal(np.sort(self.order), np.arange(n)):
            raise SnapshotError(f"{kind} state: key 'order' is not a permutation of 0 <= k < {n}")
        self.rng = _generator(snap["rng_state"])
        arrays = snap["arrays"]
        if list(arrays) != list(_SNAPSHOT_ORDER):
            raise SnapshotError(f"{kind} state: key 'arrays' must hold {list(_SNAPSHOT_ORDER)}")
        arrays = _with_far_wall_slots(arrays)
        # the kernels index by these sizes without bounds checks: each is the run's
        nx, ny = self.grid
        m = int(iprm[core.I_TREE])
        sizes = dict.fromkeys(_FLOAT_STATE + _INT_STATE, n)
        sizes.update(stress=params.bins, urand=None, prm=core.N_PRM, iprm=core.N_IPRM, acc=core.N_ACC,
                     cnt=core.N_CNT, head=nx * ny)
        st = {}
        for k in _KERNEL_ORDER:
            if k in _FLIGHT_BUFFERS:
                st[k] = np.zeros(FLIGHT_BUFFER)
            elif k in _REBUILT:
                st[k] = np.zeros(2 * m, dtype=np.int64 if k == "tree" else float)
            else:
                dtype = np.int64 if k in ("cnt", "iprm") + _INT_STATE else float
                st[k] = state_array(arrays, kind, k, dtype, (sizes[k],))
        _same_parameters(kind, st["prm"], prm, st["iprm"], iprm)
        check_state(kind, st, self.grid, RESTORE_TOLERANCE)
        st["key"][m:m + n] = np.minimum(st["coll_t"], st["cross_t"])
        core.tree_build(st["tree"], st["key"], n, m)
        self._state = self._containers(_one_block(st))
        self._order_setup()
        return self


def _with_far_wall_slots(arrays: dict) -> dict:
    """A snapshot's arrays with the far wall's slots (P_TFAR, I_FAR_KIND, A_FAR_EXCHANGED) at their
    elastic values (0) when it was made before they existed (prm, iprm and acc all of the older
    sizes); any other size is left to the size checks."""
    old = {"prm": core.N_PRM_V2, "iprm": core.N_IPRM_V2, "acc": core.N_ACC_V2}
    if all(np.ndim(arrays[k]) == 1 and len(arrays[k]) == n for k, n in old.items()):
        arrays = dict(arrays)
        for k, n in (("prm", core.N_PRM), ("iprm", core.N_IPRM), ("acc", core.N_ACC)):
            a = np.asarray(arrays[k])
            arrays[k] = np.concatenate([a, np.zeros(n - len(a), dtype=a.dtype)])
    return arrays


def _parameters(params: EngineParams, debug_overlaps: bool):
    """The cells and the kernels' parameters of ``params``: (grid (nx, ny), cell widths, prm, iprm)."""
    s, n = params, params.n_particles
    target = cell_width(n / (s.length * s.width))
    nx, cell_x = cell_grid(s.length, target)
    ny, cell_y = cell_grid(s.width, target)
    m = 1 << max(0, (n - 1).bit_length())  # leaves of the tournament tree: n rounded up to a power of 2
    prm = np.zeros(core.N_PRM)
    prm[core.P_LENGTH], prm[core.P_WIDTH] = s.length, s.width
    prm[core.P_CELL_X], prm[core.P_CELL_Y] = cell_x, cell_y
    prm[core.P_RESTITUTION] = s.restitution
    prm[core.P_TC] = s.tc
    prm[core.P_TOL] = APPROACH_TOLERANCE * math.sqrt(s.wall_temperature)
    prm[core.P_TWALL] = s.wall_temperature
    prm[core.P_ACCOMMODATION] = s.accommodation
    prm[core.P_FLIGHTS_FROM] = s.flights_from
    prm[core.P_WD_WINDOW] = s.watchdog_window
    prm[core.P_STRESS_BIN] = s.length / s.bins
    thermal_far = s.far_wall_kind_index == core.FAR_THERMAL
    prm[core.P_TFAR] = s.far_wall_temperature if thermal_far else 0.0
    iprm = np.zeros(core.N_IPRM, dtype=np.int64)
    iprm[core.I_N], iprm[core.I_TREE], iprm[core.I_NX], iprm[core.I_NY] = n, m, nx, ny
    iprm[core.I_WALL_KIND] = s.wall_kind_index
    iprm[core.I_FLIGHTS] = int(s.flights)
    iprm[core.I_WD_EVENTS] = s.watchdog_events
    iprm[core.I_DEBUG] = int(debug_overlaps)
    iprm[core.I_FAR_KIND] = s.far_wall_kind_index
    return (nx, ny), (cell_x, cell_y), prm, iprm


_PRM_NAMES = ("length", "width", "cell_x", "cell_y", "restitution", "tc", "approach_tolerance",
              "wall_temperature", "accommodation", "flights_from", "watchdog_window", "stress_bin",
              "far_wall_temperature")
_IPRM_NAMES = ("n", "tree", "nx", "ny", "wall_kind", "flights", "watchdog_events", "debug", "far_wall_kind")


def _same_parameters(kind: str, prm, want_prm, iprm, want_iprm) -> None:
    """Refuse stored parameters other than the scene's (the debug flag alone is the run's: 0 or 1)."""
    assert len(_PRM_NAMES) == core.N_PRM and len(_IPRM_NAMES) == core.N_IPRM
    for k, name in enumerate(_PRM_NAMES):
        if not prm[k] == want_prm[k]:  # bit for bit: both come from the same scene numbers
            raise SnapshotError(f"{kind} state: key 'prm' [{name}] is {float(prm[k])!r}, the scene's is "
                                f"{float(want_prm[k])!r}; a checkpoint never changes the physics")
    for k, name in enumerate(_IPRM_NAMES):
        if name == "debug" and iprm[k] in (0, 1):
            continue
        if iprm[k] != want_iprm[k]:
            raise SnapshotError(f"{kind} state: key 'iprm' [{name}] is {int(iprm[k])}, the scene's is "
                                f"{int(want_iprm[k])}{' (allowed 0 or 1)' if name == 'debug' else ''}")


def _ints_as_strings(value):
    """A generator state with every int as its decimal string (JSON readers keep 64 bits at most)."""
    if isinstance(value, dict):
        return {k: _ints_as_strings(v) for k, v in value.items()}
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if isinstance(value, (str, float)) or value is None:
        return value
    raise TypeError(f"generator state holds a {type(value).__name__}")


def _generator(plain: dict) -> np.random.Generator:
    """The generator of a state from :func:`_ints_as_strings`: each string where the bit
    generator's own state has an int is read back as that int."""
    name = plain.get("bit_generator")
    if name not in ("PCG64", "PCG64DXSM"):  # states of ints only
        raise SnapshotError(f"Simulation state: key 'rng_state' has bit generator {name!r}")

    def back(template, value, where):
        if isinstance(template, dict):
            if not isinstance(value, dict) or set(value) != set(template):
                raise SnapshotError(f"Simulation state: key {where!r} must hold {sorted(template)}")
            return {k: back(template[k], value[k], f"{where}.{k}") for k in template}
        if isinstance(template, int) and not isinstance(template, bool):
            if not isinstance(value, str) or not value.isdigit():
                raise SnapshotError(f"Simulation state: key {where!r} must be a decimal string")
            return int(value)
        return value

    bit_generator = getattr(np.random, name)()
    bit_generator.state = back(bit_generator.state, plain, "rng_state")
    return np.random.Generator(bit_generator)
