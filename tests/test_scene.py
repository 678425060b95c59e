"""Scene parsing and validation: every bad input gives a specific message."""

import math
from pathlib import Path

import numpy as np
import pytest

from granlmp.paths import SCENES_DIR
from granlmp.lattice import lattice_capacity, lattice_sites
from granlmp.placement import initial_state
from granlmp.scene import (RHO_CLOSE, Scene, SceneError, load_scene, parse_override,
                           scene_from_dict, scene_from_toml)

BASE = {"name": "t", "system": {"n_particles": 100, "length": 20.0, "width": 10.0,
                                "restitution": 0.9}}


def with_(table, key, value):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    data.setdefault(table, {})[key] = value
    return data


def error_of(data) -> SceneError:
    with pytest.raises(SceneError) as info:
        scene_from_dict(data, "x.toml")
    return info.value


def test_defaults_and_derived_quantities():
    s = scene_from_dict(BASE)
    assert s.heated_wall.kind == "thermal" and s.heated_wall.temperature == 1.0
    assert s.run.seed == 1 and s.measure.bins == 60
    assert math.isclose(s.area_fraction, 100 * math.pi / 4 / 200)
    assert math.isclose(s.density_ratio, 100 / 200 / RHO_CLOSE)
    assert math.isclose(RHO_CLOSE, 2 / math.sqrt(3))


def test_resolved_scene_round_trip():
    s = scene_from_dict(with_("measure", "histogram_positions", [0.1, 0.9]))
    text = s.to_toml()
    again = scene_from_toml(text)
    assert again == s
    assert again.to_toml() == text
    # every key is written, defaults included
    for table in ("system", "heated_wall", "run", "measure", "reference", "lammps"):
        assert f"[{table}]" in text
    assert "tc = " in text and "stiffness = " in text


@pytest.mark.parametrize("path", sorted(SCENES_DIR.rglob("*.toml")), ids=lambda p: p.stem)
def test_bundled_scenes_are_valid(path):
    scene = load_scene(path)
    assert isinstance(scene, Scene)


def test_unknown_key_suggests_nearest():
    err = error_of(with_("system", "restitusion", 0.9))
    assert err.key == "system.restitusion"
    assert "did you mean 'restitution'" in str(err)
    assert str(err).startswith("x.toml: system.restitusion:")


def test_unknown_table_suggests_nearest():
    data = dict(BASE, mesure={"bins": 3})
    assert "did you mean 'measure'" in str(error_of(data))


@pytest.mark.parametrize("table,key,value,expected", [
    ("system", "n_particles", 1.5, "expected an integer"),
    ("system", "length", "long", "expected a number"),
    ("measure", "mean_free_path", 1, "expected true or false"),
    ("heated_wall", "kind", 3, "expected a string"),
    ("measure", "histogram_positions", "mid", "expected a non-empty list"),
])
def test_wrong_types(table, key, value, expected):
    err = error_of(with_(table, key, value))
    assert err.key == f"{table}.{key}" and expected in err.message


@pytest.mark.parametrize("value", [-0.1, 1.01, float("nan")])
def test_restitution_outside_unit_interval(value):
    err = error_of(with_("system", "restitution", value))
    assert err.key == "system.restitution"
    assert "[0.0, 1.0]" in err.message


@pytest.mark.parametrize("table,key,value", [
    ("system", "length", 0.0), ("system", "width", -3.0), ("system", "n_particles", 0),
    ("run", "sampling_time", 0.0), ("run", "sample_interval", -1.0),
    ("run", "equilibration_time", -1.0), ("heated_wall", "temperature", 0.0),
    ("lammps", "stiffness", 0.0),
])
def test_non_positive_sizes_and_times(table, key, value):
    err = error_of(with_(table, key, value))
    assert err.key == f"{table}.{key}"
    assert "out of range" in err.message and "allowed" in err.message


def test_box_too_small_for_one_disk():
    err = error_of(with_("system", "width", 0.9))
    assert err.key == "system.width" and "allowed > 1" in err.message


def test_bad_choice_lists_allowed_values():
    err = error_of(with_("heated_wall", "kind", "hot"))
    assert "one of 'thermal', 'specular', 'maxwell'" in err.message


def test_too_many_disks_for_the_lattice_start():
    data = with_("system", "n_particles", 260)  # 20 x 10 box holds far fewer
    err = error_of(data)
    assert err.key == "system.n_particles"
    assert "lattice start" in err.message and "allowed [1, " in err.message


def test_random_start_refused_above_its_reach():
    data = with_("system", "n_particles", 140)  # area fraction 0.55
    data["system"]["placement"] = "random"
    err = error_of(data)
    assert "random start" in err.message and 'placement = "lattice"' in err.message


def test_sampling_interval_longer_than_sampling_time():
    data = with_("run", "sample_interval", 20.0)
    data["run"]["sampling_time"] = 10.0
    err = error_of(data)
    assert err.key == "run.sample_interval" and "longer than run.sampling_time" in err.message


def test_more_blocks_than_samples():
    data = with_("run", "blocks", 50)
    data["run"]["sampling_time"] = 10.0
    assert error_of(data).key == "run.blocks"


def test_missing_required_key():
    data = {"name": "t", "system": {"n_particles": 3, "length": 5.0, "width": 5.0}}
    err = error_of(data)
    assert err.key == "system.restitution" and "missing" in err.message


def test_invalid_toml_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(p) in str(info.value) and "not valid TOML" in str(info.value)


def test_overrides():
    s = scene_from_dict(BASE)
    t = s.with_overrides(dict([parse_override("system.restitution=0.95"),
                               parse_override("heated_wall.kind=maxwell")]))
    assert t.system.restitution == 0.95 and t.heated_wall.kind == "maxwell"
    with pytest.raises(SceneError, match="did you mean 'restitution'"):
        s.with_overrides({"system.restitutio": 0.5})
    with pytest.raises(SceneError, match=r"\[0.0, 1.0\]"):
        s.with_overrides({"system.restitution": 2.0})


def test_lattice_start_reaches_dense_scenes_without_overlap():
    s = scene_from_dict({"name": "d", "system": {"n_particles": 1108, "length": 60.0, "width": 20.0,
                                                 "restitution": 0.9}})
    pos, vel = initial_state(s)
    assert pos.shape == (1108, 2)
    assert pos[:, 0].min() >= 0.5 and pos[:, 0].max() <= 59.5
    assert pos[:, 1].min() >= 0.5 and pos[:, 1].max() <= 19.5
    from scipy.spatial import cKDTree
    assert not cKDTree(pos).query_pairs(1.0)
    # same seed, same start; the velocity variance is the initial temperature
    pos2, vel2 = initial_state(s)
    assert np.array_equal(pos, pos2) and np.array_equal(vel, vel2)
    assert abs(vel.var() - 1.0) < 5 * math.sqrt(2 / vel.size)


@pytest.mark.parametrize("length,width", [(5.0, 5.0), (1330.0, 88.0), (20.0, 2000.0)])
def test_lattice_sites_fit_odd_boxes(length, width):
    sites = lattice_sites(length, width)
    assert len(sites) > 0
    assert sites[:, 0].min() >= 0.5 - 1e-12 and sites[:, 0].max() <= length - 0.5 + 1e-12
    assert sites[:, 1].min() >= 0.5 - 1e-12 and sites[:, 1].max() <= width - 0.5 + 1e-12
    # hexagonal packing at spacing 1.01 fills the reachable area to ~0.889 minus edge losses
    phi = len(sites) * math.pi / 4 / (length * width)
    assert phi > 0.45


def test_random_start_is_uniform_and_non_overlapping():
    s = scene_from_dict({"name": "r", "system": {"n_particles": 400, "length": 40.0, "width": 40.0,
                                                 "restitution": 1.0}})
    pos, _ = initial_state(s)
    from scipy.spatial import cKDTree
    assert not cKDTree(pos).query_pairs(1.0)
    # mean x of a uniform start on [0.5, 39.5]: 20 +- 11.3/sqrt(400)
    assert abs(pos[:, 0].mean() - 20.0) < 4 * 39 / math.sqrt(12 * 400)


@pytest.mark.parametrize("length,width", [(5.0, 5.0), (1330.0, 88.0), (20.0, 2000.0), (1.2, 40.0),
                                          (3.03, 1.0), (57.3, 9.9)])
def test_lattice_capacity_counts_the_sites_without_building_them(length, width):
    assert lattice_capacity(length, width) == len(lattice_sites(length, width))


def test_the_contract_copy_of_the_close_packing_density_equals_the_analysis_one():
    from granlmp.analysis.theory.constants import RHO_CLOSE as rho_close_analysis
    assert RHO_CLOSE == rho_close_analysis


@pytest.mark.parametrize("name", ["a\nb", "a b", "../x", ".hidden", "-opt", "", "x" * 65, "naïve", "a;b"])
def test_name_outside_the_safe_set(name):
    err = error_of(dict(BASE, name=name))
    assert err.key == "name" and "allowed 1-64 characters of A-Z a-z 0-9 . _ - +" in err.message
    assert "\n" not in str(err)


@pytest.mark.parametrize("name", ["demo", "fig2_r0.995", "tc-scan-1e-06", "a+b", "0", "x" * 64])
def test_safe_names(name):
    assert scene_from_dict(dict(BASE, name=name)).name == name


def test_memory_bound_is_derived_from_the_machine(monkeypatch):
    """With 1 GiB of memory half is the budget: 100 disks in 20 x 10 fit; 2e5 and 1.2e5 disks
    (4096 bytes each) in an 800 x 800 box do not, and the limit named is what the budget
    leaves for them with the rest of the scene: that many fit."""
    import granlmp.scene as scene_module
    monkeypatch.setattr(scene_module, "machine_memory", lambda: 1 << 30)
    budget = (1 << 30) / 2
    assert scene_from_dict(BASE).system.n_particles == 100
    for n in (200_000, 120_000):
        system = {"n_particles": n, "length": 800.0, "width": 800.0, "restitution": 0.9, "placement": "lattice"}
        err = error_of({"name": "t", "system": system})
        plan = scene_module.memory_plan(scene_from_dict({"name": "t", "system": dict(system, n_particles=1)}))
        others = sum(u * b for k, (u, b, _) in plan.items() if k != "system.n_particles")
        limit = (budget - others) / scene_module.BYTES_PER_DISK
        assert err.key == "system.n_particles"
        assert f"allowed <= {limit:.4g} with the rest of this scene on this machine" in err.message
        assert "(537 MB: half of its 1.07 GB memory)" in err.message
        assert scene_from_dict({"name": "t", "system": dict(system, n_particles=int(limit))})
        error_of({"name": "t", "system": dict(system, n_particles=int(limit) + 1)})


@pytest.mark.parametrize("key,value,field", [("system.length", 1e7, "system.length"),
                                             ("run.sampling_time", 1e300, "run.sampling_time"),
                                             ("run.sample_interval", 1e-300, "run.sample_interval"),
                                             ("measure.bins", 10**9, "measure.bins"),
                                             ("measure.velocity_bins", 10**9, "measure.velocity_bins")])
def test_sizes_beyond_the_machine_name_their_key(key, value, field):
    table, name = key.split(".")
    data = with_(table, name, value)
    if table == "system":
        data = with_("system", "width", value)
        data["system"]["length"] = value
        data["system"]["n_particles"] = 10
    err = error_of(data)
    assert err.key == field and "allowed <=" in err.message and "on this machine" in err.message


def test_load_scene_validates_once_after_the_overrides(tmp_path):
    """A file invalid alone (a box beyond the machine) is accepted with overrides that fix it;
    an error in an overridden key names --set, one of the file names the file."""
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\n[system]\nn_particles = 10\nlength = 1e7\nwidth = 1e7\nrestitution = 0.9\n')
    with pytest.raises(SceneError, match=r"s\.toml: system\.length: "):
        load_scene(path)
    scene = load_scene(path, {"system.length": 20.0, "system.width": 10.0})
    assert (scene.system.length, scene.system.width) == (20.0, 10.0)
    assert scene == scene_from_dict(dict(BASE, name="s", system=dict(BASE["system"], n_particles=10)))
    with pytest.raises(SceneError, match=r"^--set: system\.restitution: 2\.0 is out of range"):
        load_scene(path, {"system.length": 20.0, "system.width": 10.0, "system.restitution": 2.0})
    with pytest.raises(SceneError, match=r"^--set: run\.sed: unknown key \(did you mean 'seed'\?\)"):
        load_scene(path, {"run.sed": 3})


# ----------------------------------------------------------------------------- the [validate] table
def test_validate_table_reads_fractions_and_percentages_and_round_trips():
    data = dict(BASE, validate={"pressure_far_wall": "1%", "density_ratio": 0.02})
    s = scene_from_dict(data)
    assert dict(s.validate) == {"pressure_far_wall": 0.01, "density_ratio": 0.02}
    text = s.to_toml()
    assert "[validate]" in text and "pressure_far_wall = 0.01" in text
    assert scene_from_toml(text) == s


def test_a_scene_without_validate_table_writes_none():
    # the runs' scene.toml, and so every run directory's identity, are unchanged by the table
    text = scene_from_dict(BASE).to_toml()
    assert "[validate]" not in text and "validate" not in text


@pytest.mark.parametrize("key, value, expected", [
    ("pressure_far_wal", 0.01, "validate.pressure_far_wal: unknown quantity (did you mean 'pressure_far_wall'?)"),
    ("pressure_far_wall", -0.01, "validate.pressure_far_wall: -0.01 is not a tolerance; allowed a fraction in (0, 1]"),
    ("pressure_far_wall", 0, "validate.pressure_far_wall: 0 is not a tolerance"),
    ("pressure_far_wall", "one percent", "validate.pressure_far_wall: 'one percent' is not a tolerance"),
    ("pressure_far_wall", "150%", "validate.pressure_far_wall: '150%' is not a tolerance"),
    ("pressure_far_wall", True, "validate.pressure_far_wall: True is not a tolerance"),
    ("pressure_far_wall", float("nan"), "is not a tolerance"),
])
def test_bad_validate_entries_name_the_key(key, value, expected):
    err = error_of(dict(BASE, validate={key: value}))
    assert expected in str(err) and str(err).startswith("x.toml: validate.")
    assert "\n" not in str(err)


def test_a_tolerance_on_what_the_scene_does_not_measure_is_refused():
    data = dict(BASE, measure={"mean_free_path": False}, validate={"collision_rate": 0.05})
    err = error_of(data)
    assert err.key == "validate.collision_rate" and "does not measure collision_rate" in str(err)
    assert "measure.mean_free_path = false" in str(err)


def test_validate_must_be_a_table():
    err = error_of(dict(BASE, validate=0.01))
    assert err.key == "validate" and "expected a table [validate]" in str(err)
