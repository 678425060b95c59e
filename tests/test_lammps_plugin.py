"""The LAMMPS plugin (fix wall/tally, compute stress/xline): built once into a per-user cache,
atomically; its wall tallies equal the event dump's on the same trajectory, on 1 and 2
ranks, and its P_xx(x) equals compute stress/cartesian's; without a compiler the engine
falls back to the dump with a one-line notice; a scene asking for the mean free path still
gets its event dumps and flights (real LAMMPS and g++, no mocks)."""

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from granlmp.lammps import run_scene
from granlmp.lammps.inputs import INPUT_FILE, command_line, input_variables, write_data_file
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


def test_mean_free_path_scene_gets_event_dumps_and_flights(tmp_path):
    """Asking for the mean free path keeps both event dumps: collisions counted, flights binned."""
    summary = run_scene(wall_scene(mean_free_path=True), tmp_path / "run", quiet=True)
    assert (tmp_path / "run" / "lammps.walls.events").exists()
    assert (tmp_path / "run" / "lammps.contacts.events").exists()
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


def test_plain_lmp_loads_the_plugin(tmp_path):
    """The documented plain run: lmp -var walls plugin -var plugin FILE (plugin load) completes."""
    scene = wall_scene()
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
    assert not (tmp_path / "w.walls.events").exists()
