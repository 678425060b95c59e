"""The LAMMPS plugin (fix wall/tally, fix flight/tally, compute stress/xline): built once into a
per-user cache, atomically; its wall tallies and its free flights and collisions equal those
of the event dumps on the same trajectory, on 1 and 2 ranks, and its P_xx(x) equals compute
stress/cartesian's; without a compiler the engine falls back to the dumps with a one-line
notice (real LAMMPS and g++, no mocks)."""

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from granlmp.checkpoint import read_checkpoint, scene_digest
from granlmp.lammps import run_scene, time_step
from granlmp.lammps.events import FlightTracker, flight_tally, read_events
from granlmp.lammps.inputs import INPUT_FILE, command_line, input_variables, write_data_file
from granlmp.lammps.runstate import CHECKPOINT_VERSION, ENGINE_NAME
from granlmp.lammps.loader import load_lammps
from granlmp.lammps.plugin import (PluginUnavailable, cache_dir, lammps_version, library_name, register,
                                   wall_tally_library)
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict

#: summary.json values made from the wall tallies
WALL_KEYS = ("energy_injected", "pressure_far_wall", "pressure_far_wall_mid", "pressure_side_walls")


def wall_scene(mean_free_path=False):
    """200 disks in 40 x 20 at r = 0.95, thermal wall, 12 time units (about 30 heated-wall hits)."""
    return scene_from_dict({"name": "walls", "system": {"n_particles": 200, "length": 40.0, "width": 20.0,
                                                        "restitution": 0.95},
                            "run": {"seed": 5, "equilibration_time": 2.0, "sampling_time": 10.0, "blocks": 5},
                            "measure": {"bins": 8, "velocity_bins": 20, "mean_free_path": mean_free_path}})


def without_compiler(monkeypatch, tmp_path):
    """No compiler and an empty plugin cache: the engine must fall back to the walls dump."""
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "empty-cache"))


def assert_same_walls(a: dict, b: dict) -> None:
    """The same kicks tallied two ways: equal to rounding, hits exactly."""
    assert a["wall_hits_sampled"] == b["wall_hits_sampled"] > 10
    for key in WALL_KEYS:
        assert a[key] == pytest.approx(b[key], rel=1e-12, abs=1e-15), key


def test_plugin_tallies_equal_event_dump_tallies(tmp_path, monkeypatch, capfd):
    """One rank: plugin, walls dump (no compiler) and the mean-free-path run (both dumps) tally alike.

    The three runs follow the same trajectory (the measurements do not touch the dynamics;
    the profiles are identical), so the sums of B - A over the same wall hits agree to
    rounding.  The fallback says so in one line.
    """
    plugin = run_scene(wall_scene(), tmp_path / "plugin", quiet=True)
    assert not (tmp_path / "plugin" / "lammps.walls.events").exists()  # no event dump at all
    assert not (tmp_path / "plugin" / "lammps.contacts.events").exists()
    mfp = run_scene(wall_scene(mean_free_path=True), tmp_path / "mfp", quiet=True)
    capfd.readouterr()
    with monkeypatch.context() as m:
        without_compiler(m, tmp_path)
        dump = run_scene(wall_scene(), tmp_path / "dump", quiet=True)
    notice = [ln for ln in capfd.readouterr().err.splitlines() if "plugin" in ln]
    assert len(notice) == 1 and "no C++ compiler" in notice[0] and "event dump" in notice[0], notice
    assert (tmp_path / "dump" / "lammps.walls.events").exists()
    assert_same_walls(plugin, dump)
    assert_same_walls(plugin, mfp)
    assert plugin["collisions_sampled"] is None and dump["collisions_sampled"] is None
    p_plugin, p_mfp = RunDir(tmp_path / "plugin").read_profiles(), RunDir(tmp_path / "mfp").read_profiles()
    np.testing.assert_array_equal(p_plugin["temperature"], p_mfp["temperature"])
    # P_xx(x): compute stress/xline (plugin) against compute stress/cartesian (fallback)
    p_dump = RunDir(tmp_path / "dump").read_profiles()
    assert np.abs(p_dump["pressure_collisional"]).max() > 0
    np.testing.assert_allclose(p_plugin["pressure_collisional"], p_dump["pressure_collisional"], rtol=1e-12)
    np.testing.assert_allclose(p_plugin["pressure_xx"], p_dump["pressure_xx"], rtol=1e-12)


def test_plugin_tallies_equal_event_dump_tallies_on_two_ranks(tmp_path, monkeypatch):
    """mpiexec -n 2: the ranks' sums reduced inside LAMMPS equal the dump's rows read by rank 0."""
    plugin = run_scene(wall_scene(), tmp_path / "plugin", quiet=True, n_procs=2)
    assert not (tmp_path / "plugin" / "lammps.walls.events").exists()
    without_compiler(monkeypatch, tmp_path)
    dump = run_scene(wall_scene(), tmp_path / "dump", quiet=True, n_procs=2)
    assert (tmp_path / "dump" / "lammps.walls.events").exists()
    assert_same_walls(plugin, dump)


def test_stress_xline_equals_stress_cartesian(tmp_path, monkeypatch):
    """The two computes on the same states (a dense box, r = 0.9): the same P_xx per bin to rounding."""
    lammps = load_lammps()
    library = wall_tally_library(lammps_version())
    scene = scene_from_dict({"name": "dense", "system": {"n_particles": 300, "length": 30.0, "width": 15.0,
                                                         "restitution": 0.9},
                             "run": {"seed": 7, "equilibration_time": 0.0, "sampling_time": 4.0, "blocks": 2},
                             "measure": {"bins": 6, "mean_free_path": False}})
    monkeypatch.chdir(tmp_path)
    write_data_file("initial.data", scene)
    variables = input_variables(scene, "s", start="data", data="initial.data", walls="plugin")
    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"] + command_line(variables))
    try:
        register(lmp, library)
        lmp.file(str(INPUT_FILE))  # pxx cartesian: compute sc is stress/cartesian
        lmp.command(f"compute sx all stress/xline {scene.system.length / 6.5!r}")
        nonzero = 0
        for _ in range(6):
            lmp.command("run 500 post no")
            a = lmp.numpy.extract_compute("sc", lammps.LMP_STYLE_GLOBAL, lammps.LMP_TYPE_ARRAY)[:, 5].copy()
            b = lmp.numpy.extract_compute("sx", lammps.LMP_STYLE_GLOBAL, lammps.LMP_TYPE_VECTOR).copy()
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-14 * np.abs(a).max())
            nonzero += int(np.count_nonzero(a))
        assert nonzero >= 6
    finally:
        lmp.close()


def test_mean_free_path_scene_gets_flights_without_event_dumps(tmp_path):
    """Asking for the mean free path with the plugin: no event dump at all (fix flight/tally),
    collisions counted, flights binned."""
    summary = run_scene(wall_scene(mean_free_path=True), tmp_path / "run", quiet=True)
    assert not (tmp_path / "run" / "lammps.walls.events").exists()
    assert not (tmp_path / "run" / "lammps.contacts.events").exists()
    assert any(ln.startswith("fix ftally all flight/tally wtally0")
               for ln in (tmp_path / "run" / "lammps.log").read_text().splitlines())
    assert summary["collisions_sampled"] > 100
    prof = RunDir(tmp_path / "run").read_profiles()
    assert np.isfinite(prof["mean_free_path"]).sum() >= 6
    assert prof["flights"].sum() > summary["collisions_sampled"]  # two flights end at each collision


def test_build_is_cached_atomic_and_keyed(tmp_path, monkeypatch):
    """Two concurrent builds into an empty cache leave one whole library and no temporary file;
    a cached library is used without a compiler; the name carries the LAMMPS version and the
    source's hash."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    version = lammps_version()
    found, errors = [], []

    def build():
        try:
            found.append(wall_tally_library(version))
        except PluginUnavailable as err:  # pragma: no cover - reported by the assertion below
            errors.append(err)

    threads = [threading.Thread(target=build) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(found) == 2 and found[0] == found[1]
    assert found[0].parent == cache_dir() == tmp_path / "granlmp" / "plugins"
    assert found[0].name == library_name(version) and version in found[0].name
    assert sorted(p.name for p in cache_dir().iterdir()) == [found[0].name]
    assert found[0].read_bytes()[:4] == b"\x7fELF"
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    assert wall_tally_library(version) == found[0]
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "other"))
    with pytest.raises(PluginUnavailable, match="no C.. compiler"):
        wall_tally_library(version)


@pytest.mark.parametrize("mean_free_path", [False, True])
def test_plain_lmp_loads_the_plugin(tmp_path, mean_free_path):
    """The documented plain run: lmp -var walls plugin -var plugin FILE (plugin load) completes,
    with fix flight/tally when the scene asks for the mean free path (-var flights 1)."""
    scene = wall_scene(mean_free_path)
    library = wall_tally_library(lammps_version())
    write_data_file(tmp_path / "initial.data", scene)
    variables = input_variables(scene, "w", start="data", data="initial.data", drive="lmp", events=1,
                                walls="plugin")
    variables.update(plugin=str(library), tsamp="2.0")
    lmp = str(Path(sys.executable).parent / "lmp")
    subprocess.run([lmp, "-in", str(INPUT_FILE), "-log", "log", "-screen", "none"] + command_line(variables),
                   check=True, cwd=tmp_path)
    log = (tmp_path / "log").read_text()
    assert "Loading plugin: fix wall/tally" in log and "fix wtally all wall/tally after wtally0" in log
    defined = any(ln.startswith("fix ftally all flight/tally wtally0") for ln in log.splitlines())
    assert defined == mean_free_path  # (the input's if line names it either way)
    assert not (tmp_path / "w.walls.events").exists() and not (tmp_path / "w.contacts.events").exists()


# ----- fix flight/tally against the event dumps and FlightTracker ---------------------------------
#: Relative tolerance of a sum of flight lengths, plugin against event dumps.  Both see the same
#: flights with the same lengths (the same doubles: positions at the end of the step, the same
#: hypot), summed in another order (C++: step by step over the local disks; Python: numpy over
#: the flights sorted by disk and step), so they differ by rounding only: at most ~n eps
#: relative for n terms of one sign (n <= 10^3 per bin here: 2e-13), measured 1e-16.
SUM_RTOL = 1e-12


def flight_sums(scene, lmp_dir, walls: str, steps: int, shell=None, newton_on=False):
    """One LAMMPS instance from the scene's start, one continuous run of ``steps`` steps.

    ``walls = "plugin"``: fix flight/tally's vector (collisions, sums (3, bins)); ``walls = "dump"``:
    the same from the two event dumps through FlightTracker.  ``shell``: fix flight/tally's shell
    keyword (the fix re-defined in place); ``newton_on``: newton pair on (heated_box.in sets off).
    """
    lammps = load_lammps()
    library = wall_tally_library(lammps_version())
    lmp_dir.mkdir()
    write_data_file(lmp_dir / "initial.data", scene)
    bins = scene.measure.bins
    variables = input_variables(scene, str(lmp_dir / "e"), start="data", data=str(lmp_dir / "initial.data"),
                                walls=walls, pxx="plugin")
    lmp = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"] + command_line(variables))
    try:
        register(lmp, library)
        lmp.file(str(INPUT_FILE))
        if newton_on:
            lmp.command("newton on off")  # pair on, bond as before
        if shell is not None:
            lmp.command(f"fix ftally all flight/tally wtally0 {bins} {scene.system.length!r} shell {shell!r}")
        lmp.command("${heat_fix}")
        lmp.command("${event_forces}")
        lmp.command(f"run {steps} post no")
        if walls == "plugin":
            values = [lmp.extract_fix("ftally", lammps.LMP_STYLE_GLOBAL, lammps.LMP_TYPE_VECTOR, k)
                      for k in range(1 + 3 * bins)]
            return flight_tally(np.array(values), bins)
        lmp.command("undump walls")
        lmp.command("undump contacts")
    finally:
        lmp.close()
    wsteps, wrows = read_events(lmp_dir / "e.walls.events", 11)
    csteps, crows = read_events(lmp_dir / "e.contacts.events", 3)
    start_x, lengths = FlightTracker(scene.system.n_particles).update(
        np.concatenate([wsteps, csteps]), np.concatenate([wrows[:, 0], crows[:, 0]]),
        np.concatenate([wrows[:, 1:3], crows[:, 1:3]]))
    idx = np.clip(np.floor(start_x * (bins / scene.system.length)).astype(int), 0, bins - 1)
    sums = np.stack([np.bincount(idx, minlength=bins).astype(float), np.bincount(idx, lengths, minlength=bins),
                     np.bincount(idx, lengths ** 2, minlength=bins)])
    return 0.5 * len(crows), sums


def test_flight_tally_equals_the_event_dumps_on_the_same_trajectory(tmp_path):
    """Serial, one continuous run of 12 time units from the same start: fix flight/tally's
    collisions and per-bin flights (count, sum of lengths, sum of squares) against the event
    dumps read by FlightTracker, the Python path of before.  The measurements do not touch the
    dynamics, so both instances follow the same trajectory: counts equal exactly, sums to
    SUM_RTOL (summation order)."""
    scene = wall_scene(mean_free_path=True)
    steps = 12 * time_step(scene).steps_per_sample
    c_plugin, s_plugin = flight_sums(scene, tmp_path / "plugin", "plugin", steps)
    c_dump, s_dump = flight_sums(scene, tmp_path / "dump", "dump", steps)
    assert c_plugin == c_dump > 500
    np.testing.assert_array_equal(s_plugin[0], s_dump[0])
    assert s_plugin[0].sum() > c_plugin  # two flights end at each collision but a disk's first
    np.testing.assert_allclose(s_plugin[1:], s_dump[1:], rtol=SUM_RTOL)


def flight_blocks(run_dir: Path) -> np.ndarray:
    """The sampler's per-block flight sums of a run (checkpoint.npz): shape (blocks, 2, bins)."""
    rd = RunDir(run_dir)
    ck = read_checkpoint(rd.checkpoint_file, engine=ENGINE_NAME, version=CHECKPOINT_VERSION,
                         scene_sha256=scene_digest(rd.read_scene()))
    return np.asarray(ck["sampler"]["flights"]["acc"]["sums"])


@pytest.mark.parametrize("n_procs", [1, 2])
def test_engine_flights_with_the_plugin_equal_the_fallback(tmp_path, monkeypatch, capfd, n_procs):
    """The engine, plugin against fallback (no compiler: event dumps and FlightTracker), same
    seed, on 1 and 2 ranks (disks migrate between the ranks; onsets of pairs across the rank
    boundary are counted once per disk, on its own rank).  The trajectory is the same (profiles
    equal exactly), so: the collisions of every interval equal, the flights of every block and
    bin equal, their length sums to SUM_RTOL; the plugin run writes no event dump, the
    fallback says so in one line (serially: granlmp.lammps.launch passes on only the progress
    lines of an MPI run's rank 0)."""
    scene = wall_scene(mean_free_path=True)
    plugin = run_scene(scene, tmp_path / "plugin", quiet=True, n_procs=n_procs)
    assert not list((tmp_path / "plugin").glob("*.events"))
    capfd.readouterr()
    without_compiler(monkeypatch, tmp_path)
    dump = run_scene(scene, tmp_path / "dump", quiet=True, n_procs=n_procs)
    notice = [ln for ln in capfd.readouterr().err.splitlines() if "plugin" in ln]
    if n_procs == 1:  # under mpiexec the launcher passes on only the progress lines of rank 0
        assert len(notice) == 1 and "free flights" in notice[0] and "event dumps" in notice[0], notice
    assert (tmp_path / "dump" / "lammps.contacts.events").exists()
    assert plugin["collisions_sampled"] == dump["collisions_sampled"] > 500
    a, b = RunDir(tmp_path / "plugin"), RunDir(tmp_path / "dump")
    np.testing.assert_array_equal(a.read_timeseries()["collisions"], b.read_timeseries()["collisions"])
    pa, pb = a.read_profiles(), b.read_profiles()
    np.testing.assert_array_equal(pa["temperature"], pb["temperature"])
    np.testing.assert_array_equal(pa["flights"], pb["flights"])
    np.testing.assert_allclose(pa["mean_free_path"], pb["mean_free_path"], rtol=SUM_RTOL)
    ba, bb = flight_blocks(tmp_path / "plugin"), flight_blocks(tmp_path / "dump")
    np.testing.assert_array_equal(ba[:, 0], bb[:, 0])
    np.testing.assert_allclose(ba[:, 1], bb[:, 1], rtol=SUM_RTOL)
    assert ba[:, 0].min() > 0


def test_flight_tally_candidate_pairs_change_no_event(tmp_path):
    """fix flight/tally tests distances over candidate pairs only (the list's pairs within
    r_i + r_j + shell, chosen anew after a neighbor build or once a disk has moved 0.45 shell)
    and, between choices, visits only the disks whose count changed or that a wall kept.  The
    same run with the default shell (a third of the skin), shell 0 (chosen at every step: the
    whole list's contacts, every disk visited: the algorithm without candidates) and shell 1
    (beyond the skin of 0.3: every pair of the list) gives bit-identical tallies (the same
    events, summed in the same order).  With newton on (counts taken anew and every disk
    visited at every step) the tallies equal the event dumps' (compute contact/atom) on the
    same trajectory: counts exactly, sums to SUM_RTOL."""
    scene = wall_scene(mean_free_path=True)
    steps = 6 * time_step(scene).steps_per_sample
    c_ref, s_ref = flight_sums(scene, tmp_path / "default", "plugin", steps)
    assert c_ref > 200 and s_ref[0].sum() > c_ref
    for shell in (0.0, 1.0):
        c, sums = flight_sums(scene, tmp_path / f"shell{shell:g}", "plugin", steps, shell=shell)
        assert c == c_ref, shell
        np.testing.assert_array_equal(sums, s_ref, err_msg=f"shell {shell}")
    c_on, s_on = flight_sums(scene, tmp_path / "newton_plugin", "plugin", steps, newton_on=True)
    c_dump, s_dump = flight_sums(scene, tmp_path / "newton_dump", "dump", steps, newton_on=True)
    assert c_on == c_dump > 200
    np.testing.assert_array_equal(s_on[0], s_dump[0])
    np.testing.assert_allclose(s_on[1:], s_dump[1:], rtol=SUM_RTOL)
