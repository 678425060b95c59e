"""The observables a scene asks for, behind one interface for both engines."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.observables import FlightObservable, ProfileObservable, VelocityHistogramObservable
from granlmp.analysis.measure.state import StateError, read_state
from granlmp.analysis.measure.stress import CollisionalStressObservable
from granlmp.analysis.measure.walls import BulkObservable, WallObservable


#: Distance from the walls of the bulk region [d]: the density oscillates within ~3 d of a wall.
BULK_MARGIN = 3.0

#: The observables of a sampler: attribute, class (None where the scene does not ask for it).
PARTS = (("profiles", ProfileObservable), ("flights", FlightObservable),
         ("histograms", VelocityHistogramObservable), ("bulk", BulkObservable),
         ("walls", WallObservable), ("stress", CollisionalStressObservable))


@dataclass
class SceneSampler:
    """The observables a scene asks for, behind one interface for both engines.

    Engines call :meth:`sample` with a :class:`Frame` at every sample time of the
    sampling window and :meth:`add_flights` with completed free flights; the
    run directory is written from :meth:`profile_columns`, :meth:`histogram_arrays`,
    :meth:`scalars` and :meth:`wall_pressures`.  Like every observable it has
    :meth:`merge`, :meth:`results`, :meth:`state` and :meth:`from_state`.
    """

    STATE_VERSION = 1

    profiles: ProfileObservable
    flights: FlightObservable | None
    histograms: VelocityHistogramObservable | None
    sample_interval: float = 1.0
    bulk: BulkObservable | None = None
    #: wall pressures per block (:class:`WallObservable`), fed by both engines
    walls: WallObservable | None = None
    #: collisional momentum transfer (:mod:`granlmp.analysis.measure.stress`), created by the first
    #: :meth:`add_collisional_transfer` of an engine that provides it
    stress: CollisionalStressObservable | None = None
    #: (rho, rho T) of the bulk in the frame last sampled, for the wall momenta that follow it
    bulk_now: tuple = (math.nan, math.nan)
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
            self.bulk_now = self.bulk.update(frame)
        if self.histograms is not None:
            self.histograms.update(frame)

    def add_flights(self, start_x: np.ndarray, lengths: np.ndarray, time) -> None:
        if self.flights is not None:
            self.flights.update_flights(start_x, lengths, time)

    def add_wall_momentum(self, time: float, duration: float, momenta, cumulative: bool = False) -> None:
        """Momenta received by (far wall, its middle half, side walls) in the interval ending at
        ``time`` (or, with ``cumulative``, since the start of the sampling window)."""
        if self.walls is not None:
            update = self.walls.update_cumulative if cumulative else self.walls.update
            update(time, duration, momenta, self.bulk_now)

    def add_binned(self, time: float, profiles: np.ndarray | None, histograms=None, bulk=None, flights=None,
                   stress=None) -> None:
        """Sums already binned by an engine, of the frames (and flights, and collisions) of the
        block of ``time`` [time]: what :meth:`sample`, :meth:`add_flights` and
        :meth:`add_collisional_stress_bins` would have added for them.

        Parameters
        ----------
        profiles : ndarray, shape (len(ProfileObservable.QUANTITIES), bins), or None (no frame)
        histograms : (counts, moments), as :meth:`VelocityHistogramObservable.update_binned`
        bulk : ndarray, shape (3, 1): frames, disks in the bulk, their sum of v^2
        flights : ndarray, shape (2, bins): flights and their summed length per bin
        stress : ndarray, shape (bins,): collisional transfer per bin
        """
        if profiles is not None:
            self.profiles.update_binned(profiles, time)
        if self.bulk is not None and bulk is not None:
            self.bulk.update_binned(bulk, time)
        if self.histograms is not None and histograms is not None:
            self.histograms.update_binned(*histograms, time)
        if self.flights is not None and flights is not None:
            self.flights.update_binned(flights, time)
        if stress is not None:
            self.add_collisional_stress_bins(stress, time)

    def add_series(self, times, duration: float, bulk_counts, bulk_v2, momenta, cumulative: bool = False) -> None:
        """The per-sample series, F samples in order (their block sums go to :meth:`add_binned`):
        the disks in the bulk and their sum of v^2 at each sample, shape (F,), and the momenta
        received by (far wall, its middle half, side walls) in the ``duration`` [time] before
        it, shape (F, 3) (with ``cumulative``, since the start of the sampling window).  The
        same as :meth:`sample` and :meth:`add_wall_momentum` sample by sample."""
        times = np.asarray(times, dtype=float).reshape(-1)
        if not len(times):
            return
        bulk = np.full((len(times), 2), np.nan)
        if self.bulk is not None:
            bulk = np.column_stack(self.bulk.update_series(bulk_counts, bulk_v2))
            self.bulk_now = (float(bulk[-1, 0]), float(bulk[-1, 1]))
        if self.walls is not None:
            self.walls.update_many(times, np.full(len(times), float(duration)), momenta, bulk, cumulative)

    def add_collisional_transfer(self, x_a: np.ndarray, x_b: np.ndarray, transfer: np.ndarray,
                                 time: float) -> None:
        """Collisions of the sampling window: centres' x and J |n_x| (see :mod:`granlmp.analysis.measure.stress`)."""
        self._stress().update(x_a, x_b, transfer, time)

    def add_collisional_stress_bins(self, sums: np.ndarray, time: float) -> None:
        """Collisional transfer binned by the engine over the interval ending at ``time``."""
        self._stress().update_binned(sums, time)

    def _stress(self):
        """The stress observable, created on first use with the profiles' bins and blocks."""
        if self.stress is None:
            p = self.profiles
            self.stress = CollisionalStressObservable(p.length, p.width, p.bins, p.acc.block_time,
                                                      p.acc.t_start, p.acc.tag)
        return self.stress

    def merge(self, other: "SceneSampler") -> "SceneSampler":
        for name, _ in PARTS:
            mine, theirs = getattr(self, name), getattr(other, name)
            if name == "stress" and mine is None and theirs is not None:
                self.stress = type(theirs).from_state(theirs.state())  # a copy: other stays its own
            elif mine is not None and theirs is not None:
                mine.merge(theirs)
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
        errors and the compressibility factor.  The pressures themselves are
        :meth:`wall_pressures`, apart, so that an engine that writes its own is not overruled."""
        out = {}
        if self.bulk is not None and self.bulk.acc.n_blocks:
            out.update(self.bulk.results())
        if self.walls is not None:
            out.update({k: v for k, v in self.walls.results().items() if k not in WallObservable.PRESSURE_KEYS})
        return out

    def wall_pressures(self) -> dict[str, float | None]:
        """``pressure_far_wall``, ``pressure_far_wall_mid``, ``pressure_side_walls``
        [energy/length^2] of :class:`WallObservable`: total momentum over span x total duration;
        None before any sample (or without walls)."""
        if self.walls is None:
            return dict.fromkeys(WallObservable.PRESSURE_KEYS)
        results = self.walls.results()
        return {k: results[k] for k in WallObservable.PRESSURE_KEYS}

    def histogram_arrays(self) -> dict[str, np.ndarray] | None:
        return None if self.histograms is None else self.histograms.results()

    def results(self) -> dict:
        """``profiles`` (:meth:`profile_columns`), ``histograms`` (:meth:`histogram_arrays`)
        and ``scalars`` (:meth:`scalars` and :meth:`wall_pressures`); NotComputedError before
        the first sample."""
        return {"profiles": self.profile_columns(), "histograms": self.histogram_arrays(),
                "scalars": {**self.scalars(), **self.wall_pressures()}}

    def state(self) -> dict:
        """Plain-data state: ``sample_interval``, ``bulk_now`` (list of 2 floats), and the state
        of each observable (:data:`PARTS`; null for one the scene does not ask for)."""
        out = {"version": self.STATE_VERSION, "sample_interval": self.sample_interval,
               "bulk_now": [float(v) for v in self.bulk_now]}
        for name, _ in PARTS:
            part = getattr(self, name)
            out[name] = None if part is None else part.state()
        return out

    @classmethod
    def from_state(cls, state: dict) -> "SceneSampler":
        kind = cls.__name__
        read_state(state, kind, cls.STATE_VERSION, {"sample_interval": float, "bulk_now": list, "profiles": dict,
                                                    **{name: (dict, type(None)) for name, _ in PARTS[1:]}})
        bulk_now = state["bulk_now"]
        if len(bulk_now) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in bulk_now):
            raise StateError(f"{kind} state: key 'bulk_now' must be a list of 2 floats")
        parts = {name: None if state[name] is None else part.from_state(state[name]) for name, part in PARTS}
        return cls(sample_interval=float(state["sample_interval"]), bulk_now=tuple(float(v) for v in bulk_now),
                   **parts)
