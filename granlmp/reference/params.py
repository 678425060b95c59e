"""A scene's parameters for the exact engine: :func:`params_from_scene`.

``reference_sim`` takes plain numbers (:class:`reference_sim.params.EngineParams`); this is
the one place that reads them off a :class:`~granlmp.scene.Scene`, the engine's random
stream included (the seed's ``STREAM_ENGINE``, :func:`granlmp.placement.rng_streams`).
"""

from __future__ import annotations

from granlmp.placement import STREAM_ENGINE, rng_streams
from granlmp.scene import Scene
from reference_sim.params import EngineParams


def params_from_scene(scene: Scene) -> EngineParams:
    """The engine's parameters of ``scene``: the system, the heated and far walls, the ``[reference]``
    knobs, the profile bins and blocks, the flights (recorded from the start of the
    sampling window when ``measure.mean_free_path``) and the seed's engine stream."""
    s, wall, ref = scene.system, scene.heated_wall, scene.reference
    return EngineParams(
        n_particles=s.n_particles, length=s.length, width=s.width, restitution=s.restitution,
        wall_kind=wall.kind, wall_temperature=wall.temperature, accommodation=wall.accommodation,
        tc=ref.tc, watchdog_window=ref.watchdog_window, watchdog_events=ref.watchdog_events,
        bins=scene.measure.bins, blocks=scene.run.blocks, flights=bool(scene.measure.mean_free_path),
        flights_from=scene.run.equilibration_time, rng=rng_streams(scene.run.seed)[STREAM_ENGINE],
        far_wall_kind=scene.far_wall.kind, far_wall_temperature=scene.far_wall.temperature)
