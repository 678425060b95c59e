"""Checkpoints are data: granlmp.checkpoint's checksummed npz, and the reference engine's use of it.

A crafted pickle is never loaded; a corrupt, truncated, wrong-engine, wrong-version or
wrong-scene checkpoint is refused with one line naming the file; what is read back is
what was written, and a resumed run is bit for bit the uninterrupted one.
"""

import math
import pickle
from pathlib import Path

import numpy as np
import pytest

import granlmp.reference
import granlmp.runs
from granlmp import cli
from granlmp.checkpoint import CheckpointError, read_checkpoint, scene_digest, write_checkpoint
from granlmp.rundir import RunDir
from granlmp.scene import scene_from_dict
from granlmp.reference import params_from_scene
from granlmp.reference.engine import CHECKPOINT_VERSION
from reference_sim.simulation import Simulation


def _state():
    return {"version": 3, "big": 2 ** 127 + 5, "negative": -7, "pi": math.pi, "nan": math.nan,
            "inf": math.inf, "minus_inf": -math.inf, "flag": True, "nothing": None, "name": "ä run",
            "ints": np.arange(5, dtype=np.int64), "matrix": np.linspace(0, 1, 6).reshape(2, 3),
            "mask": np.array([True, False]), "empty": np.zeros((0, 4)), "bytes": np.arange(3, dtype=np.uint8),
            "levels": [{"n": 1, "s": np.array([np.nan, 1e-300])}, {"n": 2, "s": None}], "tags": [1, "b"],
            "nested": {"deeper": {"x": [1.5, [2, 3]]}}}


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return type(a) is type(b) and a == b


def _write(path, state=None, engine="test", version=3, scene="s" * 64):
    write_checkpoint(path, _state() if state is None else state, engine=engine, version=version,
                     scene_sha256=scene)


def _read(path, engine="test", version=3, scene="s" * 64):
    return read_checkpoint(path, engine=engine, version=version, scene_sha256=scene)


def test_round_trip_keeps_values_and_types(tmp_path):
    path = tmp_path / "checkpoint.npz"
    _write(path)
    assert _same(_read(path), _state())
    assert not list(tmp_path.glob(".*tmp"))  # written through a temporary file, renamed into place
    with np.load(path, allow_pickle=False) as archive:  # an ordinary npz of numeric arrays
        assert {archive[name].dtype.kind for name in archive.files} <= set("biuf")


@pytest.mark.parametrize("bad, where", [({"t": (1, 2)}, "state.t"), ({"n": np.int64(3)}, "state.n"),
                                        ({"o": np.array([object()])}, "state.o"), ({1: 2}, "key 1"),
                                        ({"l": [{"__array__": "a0"}]}, "reserved")])
def test_what_is_not_plain_data_is_not_written(tmp_path, bad, where):
    with pytest.raises(TypeError, match=where):
        _write(tmp_path / "c.npz", bad)
    assert not (tmp_path / "c.npz").exists()


@pytest.mark.parametrize("kwargs, message", [({"engine": "lammps"}, "written by engine 'test', not 'lammps'"),
                                             ({"version": 4}, "checkpoint version 3, this version reads only 4"),
                                             ({"scene": "t" * 64}, "another scene")])
def test_another_engine_version_or_scene_is_refused(tmp_path, kwargs, message):
    path = tmp_path / "checkpoint.npz"
    _write(path)
    with pytest.raises(CheckpointError, match=message) as err:
        _read(path, **kwargs)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_every_flipped_bit_is_refused_or_harmless_and_every_truncation_refused(tmp_path):
    # one bit flipped at every third byte of the file (3 is prime to 8, so the flipped bit's position
    # runs through all eight; every byte in the default run took 12 s): the file is refused with one
    # line naming it, or (a flip in zip metadata that no reader uses) it reads back the very same state
    path = tmp_path / "checkpoint.npz"
    _write(path)
    good = path.read_bytes()
    refused = harmless = 0
    flipped = range(0, len(good), 3)
    for k in flipped:
        data = bytearray(good)
        data[k] ^= 1 << (k % 8)
        path.write_bytes(bytes(data))
        try:
            state = _read(path)
        except CheckpointError as err:
            assert str(path) in str(err) and "\n" not in str(err), str(err)
            refused += 1
        else:
            assert _same(state, _state()), f"byte {k}: a different state was read"
            harmless += 1
    # measured: 80 % refused; the others are zip metadata that no reader uses (times, versions
    # needed, sizes repeated in the zip64 extra fields of the local headers)
    assert refused > 0.75 * len(flipped) and harmless > 0
    # a flip inside the payload (the tree, an array's bytes) is always refused
    for needle in (b'"big":', _state()["matrix"].tobytes()[8:16]):
        k = good.index(needle) + 3
        data = bytearray(good)
        data[k] ^= 0x10
        path.write_bytes(bytes(data))
        with pytest.raises(CheckpointError):
            _read(path)
    for size in range(0, len(good), max(1, len(good) // 97)):
        path.write_bytes(good[:size])
        with pytest.raises(CheckpointError, match=str(path)):
            _read(path)


# ----- the reference engine -------------------------------------------------------------------
def _scene(total=30.0):
    return scene_from_dict({"name": "checkpoint", "system": {"n_particles": 80, "length": 16.0, "width": 10.0,
                                                             "restitution": 0.9},
                            "run": {"seed": 5, "equilibration_time": 10.0, "sampling_time": total - 10.0,
                                    "sample_interval": 1.0, "blocks": 4},
                            "measure": {"bins": 8, "trajectory_interval": 5.0, "mean_free_path": True,
                                        "velocity_histograms": True}})


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run stopped mid-way (with its checkpoint) and the same run uninterrupted."""
    whole = tmp_path_factory.mktemp("whole")
    granlmp.reference.run_scene(_scene(), whole, quiet=True)
    part = tmp_path_factory.mktemp("part")
    stopped = granlmp.reference.run_scene(_scene(), part, quiet=True, _stop_requested=lambda sim: sim.time > 17.3)
    assert stopped["status"] == "interrupted"
    granlmp.runs.write_manifest(RunDir(part), _scene(), "reference")  # as `granlmp run` writes it when a run starts
    return whole, part


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _resume_cli(out: Path, capsys) -> tuple[int, str]:
    code = cli.main(["run", "--resume", "--out", str(out), "--quiet"])
    return code, capsys.readouterr().err


def test_resume_is_bit_identical_to_the_uninterrupted_run(interrupted, tmp_path):
    whole, part = interrupted
    out = _copy(part, tmp_path / "run")
    # what is read back is what was written: the simulation's snapshot, the sampler's state
    ck = read_checkpoint(RunDir(out).checkpoint_file, engine="reference", version=CHECKPOINT_VERSION)
    sim = Simulation.restore(params_from_scene(_scene()), ck["simulation"])
    assert _same(sim.snapshot(), ck["simulation"])
    assert all(isinstance(v, str) for v in ck["simulation"]["rng_state"]["state"].values())
    summary = granlmp.reference.run_scene(None, out, resume=True, quiet=True)
    assert summary["status"] == "complete"
    for name in ("timeseries.csv", "trajectory.lammpstrj", "profiles.csv", "velocity_hist.npz"):
        assert (out / name).read_bytes() == (whole / name).read_bytes(), name
    resumed, uninterrupted = RunDir(out).read_summary(), RunDir(whole).read_summary()
    timing = ("wall_time_s", "_seconds", "_second", "cpu_time_s")
    for key, value in uninterrupted.items():
        if not key.endswith(timing):
            assert resumed[key] == value, key


def _crafted_pickle(marker: Path) -> bytes:
    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))  # loading it would create the marker file

    return pickle.dumps({"version": CHECKPOINT_VERSION, "simulation": Payload()})


def test_a_crafted_pickle_is_never_loaded(interrupted, tmp_path, capsys):
    _, part = interrupted
    marker = tmp_path / "marker"
    crafted = _crafted_pickle(marker)
    # a checkpoint.pkl beside no checkpoint.npz: not read, resume refuses
    out = _copy(part, tmp_path / "old")
    RunDir(out).checkpoint_file.unlink()
    (out / "checkpoint.pkl").write_bytes(crafted)
    code, err = _resume_cli(out, capsys)
    assert code == 3 and err.count("\n") == 1 and "no checkpoint.npz" in err and "checkpoint.pkl" in err
    # the same bytes as checkpoint.npz: refused as not a checkpoint archive
    out = _copy(part, tmp_path / "renamed")
    RunDir(out).checkpoint_file.write_bytes(crafted)
    code, err = _resume_cli(out, capsys)
    assert code == 3 and err.count("\n") == 1 and str(RunDir(out).checkpoint_file) in err
    assert not marker.exists()


def test_a_damaged_or_foreign_checkpoint_is_refused_with_one_line(interrupted, tmp_path, capsys):
    _, part = interrupted
    # a bit flipped in the middle of the file (the simulation's arrays)
    out = _copy(part, tmp_path / "flipped")
    path = RunDir(out).checkpoint_file
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x04
    path.write_bytes(bytes(data))
    code, err = _resume_cli(out, capsys)
    assert code == 3 and err.count("\n") == 1 and str(path) in err, err
    # truncated
    out = _copy(part, tmp_path / "truncated")
    path = RunDir(out).checkpoint_file
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(granlmp.reference.RunError, match=str(path)) as exc:
        granlmp.reference.run_scene(None, out, resume=True, quiet=True)
    assert "\n" not in str(exc.value)
    # the scene edited since: the checkpoint belongs to another scene
    out = _copy(part, tmp_path / "edited")
    (out / "scene.toml").write_text((out / "scene.toml").read_text().replace("restitution = 0.9", "restitution = 0.8"))
    with pytest.raises(granlmp.reference.RunError, match="another scene"):
        granlmp.reference.run_scene(None, out, resume=True, quiet=True)
    # a checkpoint of the older version, or of another engine
    for engine, version, message in (("reference", 1, "checkpoint version 1"), ("lammps", CHECKPOINT_VERSION,
                                                                                 "engine 'lammps'")):
        out = _copy(part, tmp_path / f"{engine}{version}")
        path = RunDir(out).checkpoint_file
        state = read_checkpoint(path, engine="reference", version=CHECKPOINT_VERSION)
        write_checkpoint(path, state, engine=engine, version=version,
                         scene_sha256=scene_digest(RunDir(out).read_scene()))
        with pytest.raises(granlmp.reference.RunError, match=message):
            granlmp.reference.run_scene(None, out, resume=True, quiet=True)
    # a state whose observable has a key of the wrong type, or whose kernel arrays are not
    # the scene's sizes (the compiled kernels index them unchecked): refused naming the key
    for k, (name, edit) in enumerate((
            ("'total_duration'", lambda st: st["sampler"]["walls"].update(total_duration="long")),
            ("'rx' has shape", lambda st: st["simulation"]["arrays"].update(
                rx=st["simulation"]["arrays"]["rx"][:-1])),
            ("'stop_index'", lambda st: st.update(stop_index=10 ** 6)))):
        out = _copy(part, tmp_path / f"state{k}")
        path = RunDir(out).checkpoint_file
        state = read_checkpoint(path, engine="reference", version=CHECKPOINT_VERSION)
        edit(state)
        write_checkpoint(path, state, engine="reference", version=CHECKPOINT_VERSION,
                         scene_sha256=scene_digest(RunDir(out).read_scene()))
        code, err = _resume_cli(out, capsys)
        assert code == 3 and err.count("\n") == 1 and name in err, err



def test_the_rebuilt_event_calendar_is_the_running_one_bit_for_bit():
    """The tournament tree is not stored: rebuilt on restore from the leaves' keys
    (min(coll_t, cross_t)), it equals the tree the run had, node for node, after thousands of
    events of every kind (collisions, wall hits, crossings, stale predictions)."""
    from reference_sim import core
    from granlmp.placement import initial_state

    scene = _scene()
    params = params_from_scene(scene)
    sim = Simulation(params, *initial_state(scene))
    for t in (0.7, 3.1, 9.9):
        sim.advance(t, 10 ** 6)
        restored = Simulation.restore(params, sim.snapshot())
        for name in ("tree", "key"):
            assert np.array_equal(np.asarray(restored.kernel_arrays()[name]), np.asarray(sim.kernel_arrays()[name])), name
        assert restored.advance(t + 1.0, 10 ** 6) == sim.advance(t + 1.0, 10 ** 6) == core.DONE
        assert _same(restored.snapshot(), sim.snapshot())
    counts = sim.counters()
    assert min(counts["collisions"], counts["cell_crossings"], counts["stale_events"]) > 100 and counts["heated_wall_hits"] > 10
