"""Collisional stress binning (method of planes) on hand-made collisions."""

import numpy as np

from granlmp.analysis.measure.frames import Frame
from granlmp.analysis.measure.sampler import SceneSampler
from granlmp.analysis.measure.stress import segment_bin_overlap


def test_segment_overlap_with_bins():
    edges = np.array([0.0, 1.0, 2.0, 3.0])
    ov = segment_bin_overlap(np.array([1.2, 0.5]), np.array([2.0, 2.5]), edges)
    assert np.allclose(ov, [[0.0, 0.8, 0.0], [0.5, 1.0, 0.5]])


def test_pressure_xx_of_known_frames_and_collisions(make_scene):
    # 4 bins of width 2.5 in a 10 x 10 box; every frame has one disk at x = 1 with v_x = 2,
    # and each unit of time one collision spanning x in [4, 6] with J |n_x| = 3.
    scene = make_scene(n_particles=1, length=10.0, width=10.0, run__sampling_time=10.0,
                       run__blocks=2, measure__bins=4, measure__mean_free_path=False,
                       measure__velocity_histograms=False)
    sampler = SceneSampler.for_scene(scene)
    for k in range(1, 11):
        t = float(k) - 1e-6
        sampler.sample(Frame(t, 10.0, 10.0, np.array([[1.0, 5.0]]), np.array([[2.0, 0.0]])))
        sampler.add_collisional_transfer(np.array([4.0]), np.array([6.0]), np.array([3.0]), t)
    cols = sampler.profile_columns()
    tau_w = 10 * 1.0 * 10.0  # frames * sample interval * W
    # kinetic: sum v_x^2 dt / dx = 10 * 4 * 1 / 2.5 = 16 in bin 0
    expected = np.array([16.0, 10 * 3 * 1.0 / 2.5, 10 * 3 * 1.0 / 2.5, 0.0]) / tau_w
    assert np.allclose(cols["pressure_xx"], expected)
    assert np.allclose(cols["pressure_collisional"], expected * [0, 1, 1, 0])
