"""Streaming observables on synthetic frames with known answers."""

import math

import numpy as np
import pytest

from granlmp.analysis.stats.correlated import Blocking
from granlmp.analysis.stats.block_sums import BlockAccumulator, NotComputedError, ratio_and_error
from granlmp.analysis.theory.constants import RHO_CLOSE
from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.observables import (FlightObservable, ProfileObservable, VelocityHistogramObservable,
                                  pressure_pressgen)
from granlmp.analysis.measure.state import StateError
from granlmp.analysis.measure.stress import CollisionalStressObservable
from granlmp.analysis.measure.walls import BulkObservable, WallObservable

L, W = 20.0, 10.0


def _frames(n_frames, n=400, seed=0, temperature=lambda x: np.ones_like(x), vx_sampler=None, t0=0.0):
    """Independent frames: uniform centres in [0.5, L - 0.5] x [0.5, W - 0.5], Gaussian velocities."""
    rng = np.random.default_rng(seed)
    for k in range(n_frames):
        pos = np.column_stack([rng.uniform(0.5, L - 0.5, n), rng.uniform(0.5, W - 0.5, n)])
        sd = np.sqrt(temperature(pos[:, 0]))
        vel = rng.standard_normal((n, 2)) * sd[:, None]
        if vx_sampler is not None:
            vel[:, 0] = vx_sampler(rng, n)
        yield Frame(time=t0 + k, length=L, width=W, positions=pos, velocities=vel)


def _profile(frames, bins=10, block_time=10.0, tag=0):
    obs = ProfileObservable(L, W, bins, block_time, 0.0, tag)
    for f in frames:
        obs.update(f)
    return obs


def test_reading_before_update_is_an_error():
    with pytest.raises(NotComputedError):
        ProfileObservable(L, W, 10, 1.0).results()


def test_uniform_gas():
    """Uniform gas at T = 1: density N/(L_eff W) in inner bins, T = 1, T_plus = T_minus, <|v|> = sqrt(pi/2),
    all within 4 standard errors (200 frames x 400 disks, 20 blocks); wall bins carry the reachable fraction."""
    res = _profile(_frames(200)).results()
    inner = slice(1, -1)
    rho_expected = 400 / ((L - 1.0) * W)
    for name, expected in (("density_ratio", rho_expected / RHO_CLOSE), ("temperature", 1.0),
                           ("temperature_x", 1.0), ("temperature_plus", 1.0), ("temperature_minus", 1.0),
                           ("mean_speed", math.sqrt(math.pi / 2)), ("drift_x", 0.0)):
        dev = (res[name][inner] - expected) / res[f"{name}_err"][inner]
        assert np.all(np.abs(dev) < 4), name
    # bins of width 2 touching the walls: centres reach 1.5 of 2
    np.testing.assert_allclose(res["reachable_fraction"][[0, -1]], 0.75)
    np.testing.assert_allclose(res["reachable_fraction"][inner], 1.0)
    # the paper's normalisation: sum over bins of rho * dx * W = N
    rho = res["density_ratio"] * RHO_CLOSE
    assert np.sum(rho * (L / 10) * W) == pytest.approx(400.0, rel=1e-12)
    np.testing.assert_allclose(res["pressure_eos"], pressure_pressgen(rho, res["temperature"]))


def test_linear_temperature_profile():
    """T(x) = 0.5 + x/L per component: the profile follows the bin average within 4 sigma."""
    res = _profile(_frames(200, temperature=lambda x: 0.5 + x / L)).results()
    # bin average of a linear function of uniform centres = value at the centre of the reachable part
    edges = np.linspace(0, L, 11)
    lo, hi = np.clip(edges[:-1], 0.5, L - 0.5), np.clip(edges[1:], 0.5, L - 0.5)
    expected = 0.5 + 0.5 * (lo + hi) / L
    dev = (res["temperature"] - expected) / res["temperature_err"]
    assert np.all(np.abs(dev) < 4)


def test_known_skewed_distribution():
    """v_x = Exp(1) - 1 (mean 0, variance 1, skewness 2): moments of the slab histograms within 4 sigma."""
    obs = VelocityHistogramObservable(L, [L / 2], 10.0, 8.0, 64, 10.0)
    for f in _frames(200, vx_sampler=lambda rng, n: rng.exponential(1.0, n) - 1.0):
        obs.update(f)
    res = obs.results()
    for name, expected in (("mean_vx", 0.0), ("mean_vx2", 1.0), ("mean_vx3", 2.0)):
        assert abs(res[name][0] - expected) < 4 * res[f"{name}_err"][0], name
    edges, p = res["v_edges"], res["p_vx"][0]
    centres = 0.5 * (edges[1:] + edges[:-1])
    exact = np.where(centres > -1, np.exp(-(centres + 1)), 0.0)
    inside = (centres > -0.5) & (centres < 3)
    dev = (p[inside] - exact[inside]) / res["p_vx_err"][0][inside]
    # the density at a bin centre differs from the bin average by ~ dv^2 f''/24 ~ 1e-3: below errors
    assert np.all(np.abs(dev) < 5)
    # normalisation: sum(P dv) + overflow = 1
    assert np.sum(p * np.diff(edges)) <= 1.0 + 1e-12


def test_merge_of_two_halves_equals_whole():
    frames = list(_frames(100, seed=3))
    whole = _profile(frames).results()
    first, second = _profile(frames[:55]), _profile(frames[55:])  # the split falls inside a block
    merged = first.merge(second).results()
    for key, value in whole.items():
        np.testing.assert_allclose(merged[key], value, rtol=1e-12, atol=1e-15, err_msg=key)
    # flights too
    fa, fb, fw = (FlightObservable(L, 10, 10.0) for _ in range(3))
    rng = np.random.default_rng(4)
    starts, lengths = rng.uniform(0, L, 1000), rng.exponential(2.0, 1000)
    for i in range(0, 1000, 10):
        target = fa if i < 500 else fb
        target.update_flights(starts[i:i + 10], lengths[i:i + 10], i / 10.0)
        fw.update_flights(starts[i:i + 10], lengths[i:i + 10], i / 10.0)
    merged_flights = fa.merge(fb).results()
    for key, value in fw.results().items():
        np.testing.assert_allclose(merged_flights[key], value, rtol=1e-12, err_msg=key)


def test_merge_of_two_seeds_stacks_blocks():
    a = _profile(_frames(50, seed=1), tag=1)
    b = _profile(_frames(50, seed=2), tag=2)
    merged = a.merge(b)
    assert merged.acc.n_blocks == 10
    assert merged.n_frames == 100


def test_block_errors_match_scatter_of_seeds():
    """Correlated samples (each frame repeated 5 times, i.e. a correlation time of 5 samples):
    the block error of one run matches the scatter of 24 independent seeds within a factor 1.5;
    the naive per-sample error would be sqrt(5) too small."""
    values, errors = [], []
    for seed in range(24):
        frames = []
        for f in _frames(40, n=100, seed=100 + seed):
            for rep in range(5):
                frames.append(Frame(time=f.time * 5 + rep, length=L, width=W, positions=f.positions,
                                    velocities=f.velocities))
        res = _profile(frames, bins=2, block_time=20.0).results()
        values.append(res["temperature"][0])
        errors.append(res["temperature_err"][0])
    scatter = np.std(values, ddof=1)
    mean_err = np.mean(errors)
    assert 1 / 1.5 < mean_err / scatter < 1.5


def test_ratio_and_error_unequal_blocks():
    """R = sum A / sum B exactly; the delta-method error vanishes when A is proportional to B."""
    b = np.array([1.0, 2.0, 3.0, 4.0])
    value, err = ratio_and_error(2.5 * b, b)
    assert value == pytest.approx(2.5) and err == pytest.approx(0.0, abs=1e-15)
    value, err = ratio_and_error(np.array([1.0]), np.array([2.0]))
    assert value == 0.5 and np.isnan(err)


def test_wall_observable_pressures_and_cumulative_input():
    rng = np.random.default_rng(3)
    steps = rng.exponential(1.0, size=(400, 3))
    a, b = WallObservable(20.0, 10.0, tag=1), WallObservable(20.0, 10.0, tag=2)
    for k, m in enumerate(steps):
        a.update(k + 1.0, 0.5, m, bulk=(0.3, 0.3))
    cumulative = np.cumsum(steps, axis=0)
    for k, m in enumerate(cumulative):
        b.update_cumulative(k + 1.0, 0.5, m, bulk=(0.3, 0.3))
    pa, pb = a.pressures(), b.pressures()
    total_time = 0.5 * len(steps)
    for i, (wall, span) in enumerate(zip(WallObservable.WALLS, (10.0, 5.0, 40.0))):
        # the pressure is the total momentum over span and time, whichever way it was fed
        assert pa[wall][0] == pytest.approx(steps[:, i].sum() / (span * total_time))
        assert pb[wall][0] == pytest.approx(pa[wall][0]) and pb[wall][1] == pytest.approx(pa[wall][1])
        # independent intervals: the error is the naive one
        naive = steps[:, i].std(ddof=1) / (span * 0.5) / math.sqrt(len(steps))
        assert pa[wall][1] == pytest.approx(naive, rel=0.15)
    z, z_err, _ = a.compressibility()
    assert z == pytest.approx(pa["far_wall_mid"][0] / 0.3)
    a.merge(b)  # two runs: two independent series
    assert set(a.series) == {1, 2}
    with pytest.raises(ValueError):
        a.merge(b)  # the same run twice


# ----- the protocol: update, merge, results, state / from_state -----------------------------
PLAIN = (str, int, float, bool, type(None))


def _assert_plain(value, where="state"):
    """Only str, int, float, bool, None, lists, dicts with str keys and numeric numpy arrays."""
    if isinstance(value, dict):
        for key, item in value.items():
            assert isinstance(key, str), f"{where}: key {key!r}"
            _assert_plain(item, f"{where}.{key}")
    elif isinstance(value, list):
        for k, item in enumerate(value):
            _assert_plain(item, f"{where}[{k}]")
    elif isinstance(value, np.ndarray):
        assert value.dtype.kind in "biuf", f"{where}: dtype {value.dtype}"
    else:
        assert type(value) in PLAIN, f"{where}: {type(value).__name__}"


def _assert_identical(a, b, where="results"):
    """Equal values and types, arrays bit for bit (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for key in a:
            _assert_identical(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_identical(x, y, f"{where}[{k}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert type(a) is type(b) and a == b, where


def _feed_frames(obs, seed, t0):
    for f in _frames(12, n=120, seed=seed, t0=t0):
        obs.update(f)


def _feed_accumulator(acc, seed, t0):
    rng = np.random.default_rng(seed)
    for k in range(12):
        acc.update(t0 + k + 1.0, rng.uniform(size=(2, 3)))


def _feed_flights(obs, seed, t0):
    rng = np.random.default_rng(seed)
    obs.update_flights(rng.uniform(0, L, 50), rng.exponential(2.0, 50), t0 + rng.uniform(0.5, 12, 50))


def _feed_walls(obs, seed, t0):
    rng = np.random.default_rng(seed)
    for k in range(12):
        obs.update_cumulative(t0 + k + 1.0, 1.0, obs.last + rng.exponential(1.0, 3), bulk=(0.3, 0.3))


def _feed_stress(obs, seed, t0):
    rng = np.random.default_rng(seed)
    for k in range(6):
        obs.update(rng.uniform(0, L, 20), rng.uniform(0, L, 20), rng.exponential(1.0, 20), t0 + k + 1.0)
        obs.update_binned(rng.uniform(size=obs.bins), t0 + k + 1.5)


def _feed_blocking(obs, seed, t0):
    for v in np.random.default_rng(seed).standard_normal((37, obs.m)):
        obs.update(v)


def _feed_sampler(sampler, seed, t0):
    rng = np.random.default_rng(seed)
    for f in _frames(12, n=120, seed=seed, t0=t0):
        sampler.sample(f)
        sampler.add_wall_momentum(f.time, 1.0, rng.exponential(1.0, 3))
        sampler.add_flights(rng.uniform(0, L, 10), rng.exponential(2.0, 10), f.time)
        sampler.add_collisional_stress_bins(rng.uniform(size=10), f.time)


def _sampler(make_scene, tag):
    from granlmp.analysis.measure.sampler import SceneSampler
    scene = make_scene(length=L, width=W, n_particles=120, measure__bins=10, run__blocks=4,
                       run__sampling_time=48.0)
    return SceneSampler.for_scene(scene, tag=tag)


#: (name, factory of an empty observable of run ``tag``, feed(obs, seed, t0))
CASES = [
    ("BlockAccumulator", lambda tag, _: BlockAccumulator(("a", "b"), (3,), 4.0, 0.0, tag), _feed_accumulator),
    ("ProfileObservable", lambda tag, _: ProfileObservable(L, W, 10, 4.0, 0.0, tag), _feed_frames),
    ("FlightObservable", lambda tag, _: FlightObservable(L, 10, 4.0, 0.0, tag), _feed_flights),
    ("VelocityHistogramObservable",
     lambda tag, _: VelocityHistogramObservable(L, [4.0, 10.0], 2.0, 3.0, 12, 4.0, 0.0, tag), _feed_frames),
    ("BulkObservable", lambda tag, _: BulkObservable(L, W, 3.0, 4.0, 0.0, tag), _feed_frames),
    ("WallObservable", lambda tag, _: WallObservable(L, W, tag), _feed_walls),
    ("CollisionalStressObservable", lambda tag, _: CollisionalStressObservable(L, W, 10, 4.0, 0.0, tag),
     _feed_stress),
    ("Blocking", lambda tag, _: Blocking(3), _feed_blocking),
    ("SceneSampler", lambda tag, make_scene: _sampler(make_scene, tag), _feed_sampler),
]


def _merged(make, feed, make_scene):
    """An observable after a merge: two runs (tags 1 and "b"), or for a Blocking, whose two
    series cannot be joined, a fresh series that adopts a filled one."""
    a, b = make(1, make_scene), make("b", make_scene)
    feed(a, 0, 0.0)
    feed(b, 1, 0.0)
    if isinstance(a, Blocking):
        return Blocking(a.m).merge(a)
    return a.merge(b)


@pytest.mark.parametrize("name, make, feed", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("merged", [False, True], ids=["one run", "after a merge"])
def test_state_round_trip_is_exact(name, make, feed, merged, make_scene):
    if merged:
        obs = _merged(make, feed, make_scene)
    else:
        obs = make(7, make_scene)
        feed(obs, 0, 0.0)
    state = obs.state()
    _assert_plain(state)
    assert state["version"] == 1
    copy = type(obs).from_state(state)
    _assert_identical(copy.results(), obs.results())
    _assert_identical(copy.state(), state, "state")
    # the same future: more data to both, then the same results and states
    feed(obs, 5, 12.0)
    feed(copy, 5, 12.0)
    _assert_identical(copy.results(), obs.results())
    _assert_identical(copy.state(), obs.state(), "state")
    # the state is a copy: the observable went on without changing it
    _assert_identical(type(obs).from_state(state).state(), state, "state")


def _mistyped(value):
    return "a str" if isinstance(value, dict) else {"a": "dict"}


@pytest.mark.parametrize("name, make, feed", CASES, ids=[c[0] for c in CASES])
def test_from_state_refuses_a_bad_state_naming_the_key(name, make, feed, make_scene):
    obs = make(7, make_scene)
    feed(obs, 0, 0.0)
    state = obs.state()
    cls = type(obs)
    for bad, key in ([dict(state, version=2), "'version'"], [dict(state, version="1"), "'version'"]):
        with pytest.raises(StateError, match=key):
            cls.from_state(bad)
    for key in state:
        missing = {k: v for k, v in state.items() if k != key}
        with pytest.raises(StateError, match=f"missing key '{key}'") as err:
            cls.from_state(missing)
        assert "\n" not in str(err.value)
        if key != "version":
            with pytest.raises(StateError, match=f"key '{key}'"):
                cls.from_state(dict(state, **{key: _mistyped(state[key])}))
    assert isinstance(StateError("x"), ValueError)


def test_block_accumulator_refuses_arrays_of_the_wrong_shape_and_keeps_tags_plain():
    acc = BlockAccumulator(("a", "b"), (3,), 4.0, tag=np.int64(3))
    _feed_accumulator(acc, 0, 0.0)
    state = acc.state()
    assert state["tag"] == 3 and type(state["tag"]) is int
    assert state["block_tags"] == [3, 3, 3] and state["block_indices"].tolist() == [0, 1, 2]
    assert state["sums"].shape == (3, 2, 3)
    with pytest.raises(StateError, match="'sums' has shape"):
        BlockAccumulator.from_state(dict(state, sums=state["sums"][:, :, :2]))
    with pytest.raises(StateError, match="'block_tags'"):
        BlockAccumulator.from_state(dict(state, block_tags=[3, (1, 2), 3]))
    with pytest.raises(StateError, match="names"):
        ProfileObservable.from_state({"version": 1, "length": L, "width": W, "bins": 3, "acc": state})
    with pytest.raises(ValueError, match="tag"):
        BlockAccumulator(("a",), (1,), 1.0, tag=(1, 2))


def test_wall_pressures_are_total_momentum_over_span_and_duration(make_scene):
    walls = WallObservable(L, W, tag=1)
    assert all(walls.results()[key] is None for key in WallObservable.PRESSURE_KEYS)
    rng = np.random.default_rng(8)
    momenta, durations = rng.exponential(1.0, (50, 3)), rng.uniform(0.5, 1.5, 50)
    for k, (m, dt) in enumerate(zip(momenta, durations)):
        walls.update(k + 1.0, dt, m)
    res = walls.results()
    for i, span in enumerate((W, W / 2, 2 * L)):
        assert res[WallObservable.PRESSURE_KEYS[i]] == pytest.approx(momenta[:, i].sum() / (span * durations.sum()),
                                                                     rel=1e-14)
    # two runs: the totals add (a duration-weighted mean of the runs' pressures)
    other = WallObservable(L, W, tag=2)
    other.update(1.0, 10.0, [1.0, 2.0, 3.0])
    merged = walls.merge(other).results()
    assert merged["pressure_far_wall"] == pytest.approx((momenta[:, 0].sum() + 1.0) / (W * (durations.sum() + 10)))
    # the sampler gives them apart from its scalars, which an engine adds after its own keys
    sampler = _sampler(make_scene, 3)
    _feed_sampler(sampler, 0, 0.0)
    assert not set(sampler.scalars()) & set(WallObservable.PRESSURE_KEYS)
    assert "pressure_far_wall_err" in sampler.scalars()
    assert sampler.wall_pressures() == {k: sampler.walls.results()[k] for k in WallObservable.PRESSURE_KEYS}
    assert sampler.wall_pressures()["pressure_side_walls"] > 0


def test_blocking_joins_no_two_filled_series():
    a, b = Blocking(2), Blocking(2)
    _feed_blocking(a, 0, 0.0)
    _feed_blocking(b, 1, 0.0)
    with pytest.raises(ValueError, match="combine"):
        a.merge(b)
    with pytest.raises(NotComputedError):
        Blocking(2).results()


# ----- batches and pre-binned sums: the same state as the updates they stand for -------------
@pytest.mark.parametrize("m", [1, 2, 5])
def test_blocking_update_many_is_bit_identical_to_updates(m):
    # values over six decades, so that a sum in another order would differ in its last bits
    rng = np.random.default_rng(m)
    values = rng.standard_normal((1001, m)) * 10.0 ** rng.uniform(-3, 3, (1001, 1))
    one = Blocking(m)
    for v in values:
        one.update(v)
    for splits in ([1001], [1, 2, 3, 500, 495], [7] * 143):
        batch, i = Blocking(m), 0
        for k in splits:
            batch.update_many(values[i:i + k])
            i += k
        _assert_identical(batch.state(), one.state(), f"state, batches {splits[:3]}")


def test_wall_update_many_is_bit_identical_to_updates():
    rng = np.random.default_rng(3)
    momenta = np.cumsum(rng.exponential(1.0, (60, 3)) * 10.0 ** rng.uniform(-2, 2, (60, 1)), axis=0)
    bulk = rng.uniform(0.1, 0.5, (60, 2))
    durations = rng.uniform(0.5, 1.5, 60)
    one, batch = WallObservable(L, W, 2), WallObservable(L, W, 2)
    for k in range(60):
        one.update_cumulative(float(k), durations[k], momenta[k], bulk[k])
    batch.update_many(np.arange(25.0), durations[:25], momenta[:25], bulk[:25], cumulative=True)
    batch.update_many(np.arange(25.0, 60.0), durations[25:], momenta[25:], bulk[25:], cumulative=True)
    _assert_identical(batch.state(), one.state(), "state")
    plain = WallObservable(L, W, 2)
    plain.update_many(np.arange(60.0), durations, np.diff(momenta, axis=0, prepend=0.0), bulk)
    assert plain.total_momentum == pytest.approx(one.total_momentum, rel=1e-14)
    with pytest.raises(ValueError, match="durations must be > 0"):
        plain.update_many([1.0], [0.0], [[1.0, 1.0, 1.0]], [[0.1, 0.1]])


def test_update_binned_of_a_block_equals_the_updates_of_its_frames():
    # an engine sums each frame's sums, from zero, in the order of the frames, and adds the
    # block once: the observable's block is the one of frame-by-frame updates, bit for bit
    frames = list(_frames(10, n=200, seed=4, t0=0.5))
    prof, hist, bulk = (ProfileObservable(L, W, 10, 5.0), VelocityHistogramObservable(L, [4.0, 10.0], 2.0, 3.0, 12, 5.0),
                        BulkObservable(L, W, 3.0, 5.0))
    returned = []
    for f in frames:
        prof.update(f)
        hist.update(f)
        returned.append(bulk.update(f))
    for block in (frames[:5], frames[5:]):
        p, h = ProfileObservable(L, W, 10, 5.0), VelocityHistogramObservable(L, [4.0, 10.0], 2.0, 3.0, 12, 5.0)
        sums, counts, moments = 0.0, 0.0, 0.0
        for f in block:
            sums = sums + p.binned(f)
            c, m = h.binned(f)
            counts, moments = counts + c, moments + m
        key = prof.acc.block_key(block[0].time)
        np.testing.assert_array_equal(sums, prof.acc.blocks[key])
        np.testing.assert_array_equal(counts, hist.acc.blocks[key])
        np.testing.assert_array_equal(moments, hist.moments.blocks[key])
    # the bulk: block sums apart from the per-frame series
    sampled = BulkObservable(L, W, 3.0, 5.0)
    per_frame = [sampled.binned(f) for f in frames]
    for first in (0, 5):
        block = per_frame[first:first + 5]
        sampled.update_binned(np.array([[5.0], [sum(c for c, _ in block)], [sum(v for _, v in block)]]),
                              frames[first].time)
    rho, rho_t = sampled.update_series(*np.array(per_frame).T)
    _assert_identical(sampled.state(), bulk.state(), "bulk state")
    _assert_identical([(float(a), float(b)) for a, b in zip(rho, rho_t)], returned, "bulk returned")
    with pytest.raises(ValueError, match="binned profile sums have shape"):
        prof.update_binned(np.zeros((10, 9)), 1.0)
    with pytest.raises(ValueError, match="binned histogram sums have shape"):
        hist.update_binned(np.zeros((2, 2, 13)), np.zeros((6, 2)), 1.0)
    with pytest.raises(ValueError, match="binned flight sums have shape"):
        FlightObservable(L, 10, 5.0).update_binned(np.zeros((3, 10)), 1.0)
    with pytest.raises(ValueError, match="binned bulk sums have shape"):
        bulk.update_binned(np.zeros(3), 1.0)


def test_the_written_chi_square_quantiles_are_scipys():
    from scipy import stats

    from granlmp.analysis.stats.correlated import ALPHA, CHI2_QUANTILES, chi2_quantile
    assert len(CHI2_QUANTILES) == 64
    for df, q in enumerate(CHI2_QUANTILES, start=1):
        assert q == float(stats.chi2.ppf(1.0 - ALPHA, df)), df  # bit for bit
    assert chi2_quantile(65) == float(stats.chi2.ppf(1.0 - ALPHA, 65))
