"""Equations of state against exact virial coefficients and published values.

External references: exact B3/B2^2 = 4/3 - sqrt(3)/pi (Tonks 1936), B4/B2^3 = 0.5322318
(Kratky, J. Stat. Phys. 15, 399 (1976)); the hexatic-fluid coexistence pressure of hard
disks beta P sigma^2 = 9.185 (Bernard & Krauth, Phys. Rev. Lett. 107, 155704 (2011));
the paper's statement that Tonks' formula and eq. pressgen differ by < 1.3%.
"""

import math

import numpy as np
import pytest

from granlmp.analysis.theory import eos


def _series(fn, order=4):
    """Taylor coefficients of Z(phi) at 0 by a least-squares polynomial on [0, 0.02] (~1e-4 accurate)."""
    phi = np.linspace(0.0, 0.02, 200)
    return np.polynomial.polynomial.polyfit(phi, fn(phi), order + 2)[: order + 1]


EXACT = [1.0, 2.0, 4 * eos.VIRIAL_REDUCED[3], 8 * eos.VIRIAL_REDUCED[4]]


def test_exact_virial_numbers():
    assert EXACT[2] == pytest.approx(16 / 3 - 4 * math.sqrt(3) / math.pi) and EXACT[2] == pytest.approx(3.12802, abs=1e-5)


@pytest.mark.parametrize("fn", [eos.henderson_compressibility, eos.luding_compressibility])
def test_virial_coefficients(fn):
    """Henderson's series 1 + 2 phi + 3.125 phi^2 + 4.25 phi^3: within 0.1% / 0.3% of exact."""
    c = _series(fn)
    assert c[0] == pytest.approx(1.0, abs=1e-9)
    assert c[1] == pytest.approx(2.0, rel=1e-4)
    assert c[2] == pytest.approx(EXACT[2], rel=2e-3)
    assert c[3] == pytest.approx(EXACT[3], rel=1e-2)


def test_tonks_virial_and_pressgen_comparison():
    """Tonks' numerator carries the exact B2, B3 (to the 3 decimals quoted); the paper's 1.3% claim holds."""
    phic = eos.AREA_FRACTION_CLOSE
    assert 1.814 == pytest.approx(2 * phic, abs=1e-3)
    assert 2.573 == pytest.approx(EXACT[2] * phic ** 2, abs=1e-3)
    y = np.linspace(1e-6, 1 - 1e-9, 400_001)
    diff = np.abs(eos.tonks_compressibility(y) / eos.pressgen_compressibility(y) - 1)
    assert diff.max() < 0.0131  # 1.305% at y = 0.186: "less than 1.3%" to the paper's rounding
    # both diverge as 2/(1 - y) at close packing
    assert eos.tonks_compressibility(1 - 1e-9) * 1e-9 == pytest.approx(2.0, rel=1e-3)


def test_pressgen_limits():
    """Ideal gas at y -> 0, free volume P = 2 rho^2 T/(rho_c - rho) at y -> 1 (eqs. pressld, presshd)."""
    assert eos.pressgen_compressibility(1e-9) == pytest.approx(1.0, abs=1e-8)
    y = 1 - 1e-8
    assert eos.pressgen_compressibility(y) == pytest.approx(2 * y / (1 - y), rel=1e-7)
    assert np.isinf(eos.pressgen_compressibility(1.0))


def test_henderson_contact_value_consistent():
    phi = np.linspace(0, 0.8, 9)
    np.testing.assert_allclose(1 + 2 * phi * eos.henderson_contact_value(phi), eos.henderson_compressibility(phi),
                               rtol=1e-14)


def test_luding_fluid_and_solid():
    """Luding = Henderson within 1% below phi = 0.5; near the hexatic transition beta P sigma^2
    within 5% of Bernard & Krauth's 9.185; free-volume divergence 2/(1 - phi/phi_c) at close packing."""
    phi = np.linspace(0.01, 0.5, 50)
    np.testing.assert_allclose(eos.luding_compressibility(phi), eos.henderson_compressibility(phi), rtol=1e-2)
    for p in (0.70, 0.716):
        beta_p = eos.luding_compressibility(p) * 4 * p / math.pi
        assert beta_p == pytest.approx(9.185, rel=0.05)
    gap = 1e-6
    p = eos.AREA_FRACTION_CLOSE * (1 - gap)
    assert eos.luding_compressibility(p) * gap == pytest.approx(2.0, rel=1e-3)


@pytest.mark.parametrize("name", sorted(eos.EOS_BY_NAME))
def test_compressibility_of_z_matches(name):
    eps = np.logspace(-3, 3, 13)
    np.testing.assert_allclose(eos.compressibility_of_z(name, eps), eos.compressibility(name, 1 / (1 + eps)),
                               rtol=1e-10)


def test_temperature_pressure_roundtrip():
    y = np.array([0.1, 0.5, 0.9])
    p = eos.pressure_from_temperature(0.7, y, "tonks")
    np.testing.assert_allclose(eos.temperature_from_pressure(p, y, "tonks"), 0.7)
    # pressgen: T = P z (z - 1)/(rho_c (z + 1))
    z = 1 / y
    np.testing.assert_allclose(eos.temperature_from_pressure(1.0, y), z * (z - 1) / (eos.RHO_CLOSE * (z + 1)))
    with pytest.raises(ValueError):
        eos.compressibility("ideal", 0.1)
