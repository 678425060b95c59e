"""``granlmp analyse DUMP --scene SCENE --out DIR``: the run directory's profiles from a LAMMPS dump alone.

Frames are streamed from the dump through MDAnalysis
(:func:`analysis.frames.frames_from_lammps_dump`) into the same
:class:`analysis.sampler.SceneSampler` the engines use, at the sample
times of the scene's sampling window (t = equilibration_time + k
sample_interval, k = 1..n_samples); frames at other times are skipped.
Writes ``profiles.csv`` and ``velocity_hist.npz`` (mean_free_path is empty:
a dump holds no collisions).
"""

from __future__ import annotations

import argparse
import sys

from analysis.frames import frames_from_lammps_dump
from analysis.sampler import SceneSampler
from granlmp.lammps.contact import time_step
from granlmp.rundir import RunDir
from granlmp.scene import SceneError, load_scene


def main(dump, scene_path, out_dir) -> int:
    """``granlmp analyse``: write profiles.csv and velocity_hist.npz of ``dump`` into ``out_dir``; returns 0."""
    analyse_dump(dump, scene_path, out_dir)
    return 0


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
    ap.add_argument("--scene", required=True)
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
