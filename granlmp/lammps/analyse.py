"""``granlmp analyse DUMP --scene SCENE --out DIR`` (or ``granlmp analyse RUNDIR``): a run
directory's profiles from a LAMMPS dump alone, streamed through the engines' SceneSampler at
the scene's sample times; writes ``profiles.csv`` and ``velocity_hist.npz``.  How a direct
``lmp`` run is analysed: docs/lammps_engine.md ("granlmp analyse: profiles from a dump").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from granlmp.analysis.measure.frames import frames_from_lammps_dump
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.lammps.contact import time_step
from granlmp.lammps.inputs import TRAJECTORY_NAME
from granlmp.rundir import RunDir
from granlmp.scene import SceneError, load_scene


def main(dump, scene_path, out_dir) -> int:
    """``granlmp analyse``: write profiles.csv and velocity_hist.npz of ``dump`` (a dump file or
    a run directory, :func:`dump_and_scene`) into ``out_dir``; returns 0."""
    analyse_dump(*dump_and_scene(dump, scene_path), out_dir)
    return 0


def dump_and_scene(source, scene_path=None) -> tuple[Path, Path]:
    """(dump, scene file) of ``granlmp analyse SOURCE [--scene SCENE]``.

    A directory ``source`` is a run directory: its ``lammps.lammpstrj`` and, without
    ``scene_path``, its ``scene.toml``.  A file ``source`` is the dump itself and needs
    ``scene_path``.

    Raises
    ------
    SceneError
        key ``DUMP`` or ``--scene``: a path that is missing, or a run directory without its dump.
    """
    source = Path(source)
    if source.is_dir():
        dump = source / TRAJECTORY_NAME
        scene_file = Path(scene_path) if scene_path is not None else RunDir(source).scene_file
        if not scene_file.is_file():
            raise SceneError("--scene", f"{source} holds no {scene_file.name}: name the run's scene with --scene")
        if not dump.is_file():
            raise SceneError("DUMP", f"{source} holds no {TRAJECTORY_NAME}: the run wrote no trajectory "
                             "(its scene's measure.trajectory_interval is 0; set it > 0 to dump frames)")
        return dump, scene_file
    if not source.is_file():
        raise SceneError("DUMP", f"{source}: no such dump file or run directory")
    if scene_path is None:
        raise SceneError("--scene", f"{source} is a dump file: name its scene with --scene "
                         "(only a run directory holds its own)")
    return source, Path(scene_path)


def analyse_dump(dump, scene_path, out_dir) -> dict:
    """Analyse ``dump`` with the scene at ``scene_path``; write into ``out_dir``; return the profile columns.

    The time step is the LAMMPS engine's for the scene
    (:func:`granlmp.lammps.contact.time_step`), so steps in the dump map to times.
    """
    scene = load_scene(scene_path)
    dt = time_step(scene).dt
    sampler = SceneSampler.for_scene(scene)
    sampler.flights = None  # no collisions in a dump
    used = 0
    for frame in frames_from_lammps_dump(dump, scene.system.length, scene.system.width, dt):
        if scene.sample_index(frame.time) is None:
            continue
        sampler.sample(frame)
        used += 1
    if used == 0:
        raise SceneError("run", f"{dump}: no frame at the sample times of the scene's sampling window")
    rd = RunDir(out_dir).create()
    cols = sampler.profile_columns()
    rd.write_profiles(cols)
    hist = sampler.histogram_arrays()
    if hist is not None:
        rd.write_histograms(hist)
    return cols


def cli(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granlmp analyse", description=__doc__.splitlines()[0])
    ap.add_argument("dump")
    ap.add_argument("--scene")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    try:
        main(args.dump, args.scene, args.out)
    except (SceneError, ValueError, OSError) as err:
        print(f"granlmp analyse: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(cli())
