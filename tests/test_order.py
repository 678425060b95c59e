"""Bond-orientational order (granlmp.analysis.measure.order): exact values on lattices, symmetry, and the profile."""

import math

import numpy as np
import pytest

from granlmp.analysis.measure.order import local_psi6, psi6_profile


def _lattice(nx=16, ny=16, a=1.05, angle=0.0, origin=(2.0, 2.0)):
    pts = np.array([(i * a + (j % 2) * a / 2, j * a * math.sqrt(3) / 2) for i in range(nx) for j in range(ny)])
    c, s = math.cos(angle), math.sin(angle)
    return pts @ np.array([[c, s], [-s, c]]) + np.asarray(origin)


def test_hexagonal_lattice_has_unit_order_at_every_disk():
    """Every bond of a hexagonal lattice is at a multiple of 60 degrees: psi_6 = 1, edge disks too."""
    psi = local_psi6(_lattice())
    assert np.allclose(psi, 1.0, atol=1e-12)


def test_rotation_multiplies_psi6_by_its_phase():
    """Rotating the lattice by theta gives psi_6 = exp(6 i theta) (the bond angles shift by theta)."""
    theta = 0.1
    psi = local_psi6(_lattice(angle=theta, origin=(30.0, 30.0)))
    assert np.allclose(psi, np.exp(6j * theta), atol=1e-12)


def test_random_points_have_incoherent_order():
    """Uniform random points: the mean local |psi_6| is ~0.5 (a few neighbours at random angles) and the
    coherent |<psi_6>| over N disks is ~N^(-1/2); seeded."""
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 40, (1200, 2))
    psi = local_psi6(pts)
    assert 0.35 < np.mean(np.abs(psi)) < 0.65
    assert abs(np.mean(psi)) < 5 / math.sqrt(len(pts))


def test_profile_separates_crystal_from_gas():
    """A box whose left half is gas and right half a lattice: the profile's coherent order is ~1 in the
    right half and small in the left, averaged over frames."""
    rng = np.random.default_rng(7)
    lattice = _lattice(nx=18, ny=18, origin=(21.0, 0.5))
    lattice = lattice[lattice[:, 0] < 40]
    frames = []
    for _ in range(4):
        gas = rng.uniform([0, 0], [20, 16], (300, 2))
        frames.append(np.vstack([gas, lattice]))
    prof = psi6_profile(frames, np.linspace(0, 40, 9))
    assert prof.frames == 4 and prof.x.shape == (8,)
    assert np.all(prof.coherent[5:7] > 0.99)
    assert np.all(prof.coherent[:3] < 0.3)
    assert np.all(prof.local[5:7] > 0.99) and np.all(prof.local[:3] < 0.7)
    with pytest.raises(ValueError):
        psi6_profile([], np.linspace(0, 40, 9))
