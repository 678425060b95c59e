"""Initial positions and velocities, shared by both engines.

Both engines start from the same state for the same seed, so that a
cross-check differs only by the dynamics.  Disk centres stay d/2 away from
every wall; no two disks overlap.

* ``random``: sequential random insertion (uniform, rejection on a cell grid).
  Practical up to area fraction ~0.45 (insertion jams at 0.547).
* ``lattice``: a hexagonal lattice of spacing (1 + gap) d filling the box,
  from which disks are removed at random until N remain; reaches area
  fraction ~0.88.
"""

from __future__ import annotations

import math

import numpy as np

from granlmp.lattice import LATTICE_GAP, lattice_sites
from granlmp.scene import Scene, SceneError

#: Streams of numpy.random.SeedSequence(seed).spawn(): one per use, so that
#: changing how one part consumes random numbers leaves the others unchanged.
STREAM_PLACEMENT, STREAM_VELOCITIES, STREAM_ENGINE = 0, 1, 2


def rng_streams(seed: int, n: int = 3) -> list[np.random.Generator]:
    """Independent generators derived from one seed."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def random_positions(n: int, length: float, width: float, rng: np.random.Generator,
                     min_distance: float = 1.0 + LATTICE_GAP, max_tries: int = 2000) -> np.ndarray:
    """Random sequential insertion of n disks, no pair closer than ``min_distance``."""
    cell = min_distance
    nx, ny = max(1, int(length // cell)), max(1, int(width // cell))
    grid: dict[tuple[int, int], list[int]] = {}
    pos = np.empty((n, 2))
    placed = 0
    while placed < n:
        for _ in range(max_tries):
            p = rng.uniform([0.5, 0.5], [length - 0.5, width - 0.5])
            cx, cy = min(int(p[0] // cell), nx - 1), min(int(p[1] // cell), ny - 1)
            ok = True
            for ix in range(cx - 1, cx + 2):
                for iy in range(cy - 1, cy + 2):
                    for k in grid.get((ix, iy), ()):
                        if (pos[k, 0] - p[0]) ** 2 + (pos[k, 1] - p[1]) ** 2 < min_distance ** 2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[placed] = p
                grid.setdefault((cx, cy), []).append(placed)
                placed += 1
                break
        else:
            raise SceneError("system.n_particles",
                             f"random insertion stalled after placing {placed} of {n} disks; "
                             "use system.placement = \"lattice\"")
    return pos


def resolved_placement(scene: Scene) -> str:
    if scene.system.placement != "auto":
        return scene.system.placement
    return "random" if scene.area_fraction < 0.3 else "lattice"


def initial_state(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 2) [length] and velocities (N, 2) [length/time] at t = 0.

    Velocity components are Gaussian with variance ``system.initial_temperature``.
    """
    s = scene.system
    rng_pos, rng_vel, _ = rng_streams(scene.run.seed)
    if resolved_placement(scene) == "random":
        pos = random_positions(s.n_particles, s.length, s.width, rng_pos)
    else:
        sites = lattice_sites(s.length, s.width)
        if len(sites) < s.n_particles:
            raise SceneError("system.n_particles", f"only {len(sites)} lattice sites; allowed [1, {len(sites)}]")
        keep = np.sort(rng_pos.choice(len(sites), size=s.n_particles, replace=False))
        pos = sites[keep]
    vel = rng_vel.normal(0.0, math.sqrt(s.initial_temperature), size=(s.n_particles, 2))
    return pos, vel
