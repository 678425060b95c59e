"""reference_sim's own parameters and snapshot checks, and the adapter that builds them from a scene."""

import ast
import dataclasses
import pathlib

import numpy as np
import pytest

import reference_sim
from granlmp.placement import STREAM_ENGINE, initial_state, rng_streams
from granlmp.reference import params_from_scene
from granlmp.scene import HEATED_WALL_KINDS, scene_from_dict
from reference_sim import core
from reference_sim.params import EngineParams
from reference_sim.simulation import Simulation
from reference_sim.snapshot import SnapshotError

REPO = pathlib.Path(__file__).resolve().parents[1]


def _scene(**heated):
    return scene_from_dict({"name": "p", "system": {"n_particles": 20, "length": 12.0, "width": 10.0,
                                                    "restitution": 0.9},
                            "heated_wall": heated,
                            "run": {"seed": 7, "equilibration_time": 3.0, "sampling_time": 6.0, "blocks": 3},
                            "measure": {"bins": 6}})


def test_the_heated_wall_kinds_are_the_scenes():
    assert reference_sim.HEATED_WALL_KINDS == HEATED_WALL_KINDS
    assert [reference_sim.HEATED_WALL_KINDS.index(k) for k in ("thermal", "specular", "maxwell")] == \
        [core.WALL_THERMAL, core.WALL_SPECULAR, core.WALL_MAXWELL]


def test_reference_sim_imports_nothing_of_granlmp():
    for path in sorted((REPO / "reference_sim").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] in ("granlmp", "analysis", "benchmarks") for n in names), \
                f"{path.name} line {node.lineno}: {names}"


def test_params_from_scene_reads_every_field():
    scene = _scene(kind="maxwell", temperature=2.0, accommodation=0.4)
    p = params_from_scene(scene)
    assert (p.n_particles, p.length, p.width, p.restitution) == (20, 12.0, 10.0, 0.9)
    assert (p.wall_kind, p.wall_kind_index, p.wall_temperature, p.accommodation) == ("maxwell", core.WALL_MAXWELL,
                                                                                      2.0, 0.4)
    assert (p.tc, p.watchdog_window, p.watchdog_events) == (scene.reference.tc, scene.reference.watchdog_window,
                                                            scene.reference.watchdog_events)
    assert (p.bins, p.blocks, p.flights, p.flights_from) == (6, 3, bool(scene.measure.mean_free_path), 3.0)
    expected = rng_streams(7)[STREAM_ENGINE].random(5)
    assert np.array_equal(p.new_rng().random(5), expected)
    assert np.array_equal(p.new_rng().random(5), expected)  # each copy from the stream's start
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.tc = 1.0
    with pytest.raises(ValueError, match="wall_kind"):
        dataclasses.replace(p, wall_kind="hot")


def test_one_params_makes_the_same_run_twice():
    scene = _scene()
    p = params_from_scene(scene)
    pos, vel = initial_state(scene)
    a, b = Simulation(p, pos, vel), Simulation(p, pos, vel)
    a.advance(20.0, 10**6), b.advance(20.0, 10**6)
    assert a.counters() == b.counters() and np.array_equal(a.velocities(), b.velocities())


def test_simulation_takes_engine_params_only():
    scene = _scene()
    with pytest.raises(TypeError, match="EngineParams"):
        Simulation(scene, *initial_state(scene))
    assert isinstance(params_from_scene(scene), EngineParams)


def test_a_snapshot_of_other_sizes_is_a_snapshot_error():
    scene = _scene()
    sim = Simulation(params_from_scene(scene), *initial_state(scene))
    snap = sim.snapshot()
    other = dataclasses.replace(params_from_scene(scene), n_particles=19)
    with pytest.raises(SnapshotError, match="key 'order' has shape"):
        Simulation.restore(other, snap)
    with pytest.raises(SnapshotError, match="key 'version' is 9"):
        Simulation.restore(params_from_scene(scene), dict(snap, version=9))
    assert issubclass(SnapshotError, ValueError)


@pytest.mark.parametrize("state, fields", [
    ({"version": 1, "a": 1.5}, {"a": float}),
    ({"version": 1, "a": True}, {"a": int}),
    ({"version": 2, "a": 1}, {"a": int}),
    ({"version": 1}, {"a": float}),
    ([1, 2], {"a": float}),
    ({"version": 1, "a": np.zeros(3)}, {"a": np.ndarray}),
    ({"version": 1, "a": np.array(["x"])}, {"a": np.ndarray}),
    ({"version": 1, "a": None}, {"a": (float, type(None))}),
])
def test_the_engine_s_copy_of_the_state_checks_agrees_with_the_observables(state, fields):
    """reference_sim keeps its own copy of the plain-data state checks (it imports nothing of
    granlmp); both accept the same states and refuse the others with the same line."""
    from granlmp.analysis.measure import state as observables_state
    from reference_sim import snapshot

    outcomes = []
    for module, error in ((snapshot, snapshot.SnapshotError), (observables_state, observables_state.StateError)):
        try:
            module.read_state(state, "X", 1, fields)
            outcomes.append("ok")
        except error as err:
            outcomes.append(str(err))
    assert outcomes[0] == outcomes[1]
    if isinstance(state, dict) and isinstance(state.get("a"), np.ndarray) and state["a"].dtype.kind == "f":
        assert np.array_equal(snapshot.state_array(state, "X", "a", float, (3,)),
                              observables_state.state_array(state, "X", "a", float, (3,)))
        for shape in ((4,), (3, 1)):
            lines = []
            for module in (snapshot, observables_state):
                with pytest.raises(ValueError) as err:
                    module.state_array(state, "X", "a", float, shape)
                lines.append(str(err.value))
            assert lines[0] == lines[1]
