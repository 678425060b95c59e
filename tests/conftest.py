"""Shared test fixtures and the opt-in slow validation set (``pytest --runslow``)."""

import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the slow validation tests (marked @pytest.mark.slow)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip_slow = pytest.mark.skip(reason="slow validation: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip_slow)


@pytest.fixture
def make_scene():
    """Factory of small validated scenes: ``make_scene(n_particles=2, length=5.0, ...)``.

    Keyword arguments are dotted scene keys with '.' written as '__'
    (``run__seed=3``) or plain system keys.
    """
    from granlmp.scene import scene_from_dict

    def factory(name="test", **kwargs):
        data = {"name": name,
                "system": {"n_particles": 10, "length": 10.0, "width": 10.0, "restitution": 1.0},
                "run": {"equilibration_time": 0.0, "sampling_time": 10.0, "sample_interval": 1.0,
                        "blocks": 2}}
        for key, value in kwargs.items():
            table, _, field = key.partition("__")
            if not field:
                table, field = "system", key
            data.setdefault(table, {})[field] = value
        return scene_from_dict(data)

    return factory
