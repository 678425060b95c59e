"""The observables a scene asks for, behind one interface for both engines."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis.frames import Frame
from analysis.observables import FlightObservable, ProfileObservable, VelocityHistogramObservable
from analysis.stress import CollisionalStressObservable
from analysis.walls import BulkObservable, WallObservable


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
