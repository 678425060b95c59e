"""Closures of the density equation: the coefficients of d/dx[A(z) z'] = B(z) and T(z).

:class:`Closure` is the interface; :class:`PaperClosure` is the paper's (eq. m3
with eq. lgen and an equation of state; with eq. pressgen it is eq. zgen).  The
Enskog closure is in :mod:`granlmp.analysis.theory.enskog`; the solver in :mod:`granlmp.analysis.theory.hydro`.
"""

from __future__ import annotations

import abc
import math

import numpy as np
from scipy.interpolate import CubicSpline

from granlmp.errors import InputError
from granlmp.analysis.theory import eos as _eos
from granlmp.analysis.theory import eos_measured
from granlmp.analysis.theory.constants import ALPHA_PAPER, GAMMA_PAPER

#: EOS names of the paper closure: those of ``eos.EOS_BY_NAME`` and "measured", the exact engine's own
#: (:mod:`granlmp.analysis.theory.eos_measured`)
PAPER_EOS = (*_eos.EOS_BY_NAME, "measured")
#: The paper's constant in eq. lgen, a = 1 - sqrt(3/8).
A_LGEN = 1.0 - math.sqrt(3.0 / 8.0)
#: sqrt(32/3), from the mean free path in units of d.
SQRT_32_3 = math.sqrt(32.0 / 3.0)


#: the table of a tabulated closure: s = ln(z - 1) from ln(1e-8) to ln(1e6) in steps of 0.005 (the cubic
#: spline's relative error ~ step^4/384 times the coefficients' fourth derivative: below 1e-9 where they
#: are smooth, ~1e-6 beside a knot of the measured EOS's C1 spline, far below the table's errors)
TABLE_S = (math.log(1e-8), math.log(1e6), 0.005)


class HydroError(InputError):
    """Bad input to the solver or a problem without solution; ``str(err)`` is one line
    naming the parameter and its allowed range."""


def derivative_step(eps, log_variables: bool):
    """Step of the 5-point derivative in z of an EOS factor f(z) at z - 1 = eps.

    Relative, 1e-4 eps, where f vanishes at close packing (log variables);
    otherwise 1e-3 max(min(eps, 1), 1e-3), so that rounding of f (finite at
    z = 1) does not make the derivative noisy at small eps.
    """
    eps = np.asarray(eps, dtype=float)
    if log_variables:
        return 1e-4 * eps
    return 1e-3 * np.maximum(np.minimum(eps, 1.0), 1e-3)


def five_point_derivative(fn, x, h):
    """(f(x-2h) - 8 f(x-h) + 8 f(x+h) - f(x+2h)) / 12h, with one call of the elementwise ``fn``."""
    x = np.asarray(x, dtype=float)
    h = np.broadcast_to(np.asarray(h, dtype=float), x.shape)
    offsets = np.array([-2.0, -1.0, 1.0, 2.0]).reshape((4,) + (1,) * x.ndim)
    v = fn(x[None, ...] + offsets * h[None, ...])
    return (v[0] - 8 * v[1] + 8 * v[2] - v[3]) / (12 * h)


class Closure(abc.ABC):
    """The coefficients of d/dx[A(z) z'] = B(z) and the temperature T = (P/rho_c) f(z).

    Every function takes eps = z - 1 (shape (K,)), so that closures stay exact near
    close packing.  Subclasses give :meth:`flux_coefficients` and
    :meth:`temperature_factor`; :meth:`log_coefficients` (R and h' of the module
    docstring) defaults to 5-point finite differences of ln(A eps) in s = ln eps.
    """

    name = "closure"
    dissipative = True
    #: Lowest ln(z - 1) the root find tries: -745 (the smallest double) where the
    #: coefficients in s = ln(z - 1) stay finite (eq. zgen with pressgen); closures
    #: whose T stays finite at close packing have R ~ 1/(z - 1) and stop at z - 1 = 1e-8.
    min_log_eps = math.log(1e-8)
    #: Integrate in (ln(z - 1), d ln(z - 1)/dx) (True) or in (z - 1, A dz/dx) (False): the
    #: linear state suits closures with finite A at close packing (finite T there).
    log_variables = False

    @abc.abstractmethod
    def flux_coefficients(self, eps):
        """(A(z), B(z)) of eq. zgen in conservative form, each shape (K,)."""

    @abc.abstractmethod
    def temperature_factor(self, eps):
        """f(z) in T = (P / rho_c) f(z), shape (K,)."""

    #: evaluate R and h' from a table made once per closure object (a cubic spline in s = ln(z - 1) of
    #: ln R and h', :data:`TABLE_S`) instead of at every step of the integration: for coefficients that
    #: cost a spline evaluation each (the measured contact value or EOS: ~12 calls per right-hand side)
    tabulated = False

    def log_coefficients(self, eps):
        """(R, h') at eps = z - 1: from the table when :attr:`tabulated`, else :meth:`direct_log_coefficients`."""
        if not self.tabulated:
            return self.direct_log_coefficients(eps)
        eps = np.asarray(eps, dtype=float)
        table = self.__dict__.get("_log_table")
        if table is None:
            lo, hi, step = TABLE_S
            grid = np.arange(max(lo, self.min_log_eps), hi + step, step)
            rate, hprime = self.direct_log_coefficients(np.exp(grid))
            spline = CubicSpline(grid, np.stack([np.log(rate), hprime], axis=-1))
            table = self._log_table = (spline.x, spline.c, step)
        x, c, step = table
        if eps.size == 1 and float(eps.flat[0]) > 0.0:  # the integrator's one point a call: plain floats
            sv = math.log(float(eps.flat[0]))                 # are ~10x cheaper than arrays
            if x[0] <= sv <= x[-1]:
                i = min(int((sv - x[0]) / step), x.size - 2)
                t = sv - x[i]
                (a0, b0), (a1, b1), (a2, b2), (a3, b3) = c[:, i].tolist()
                return (np.full(eps.shape, math.exp(((a0 * t + a1) * t + a2) * t + a3)),
                        np.full(eps.shape, ((b0 * t + b1) * t + b2) * t + b3))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(eps)
        if not ((s >= x[0]) & (s <= x[-1])).all():  # outside the table (z - 1 <= 0 included): as untabulated
            return self.direct_log_coefficients(eps)
        # the spline's pieces evaluated by hand (Horner): CubicSpline.__call__ costs ~10x more a call
        i = np.minimum(((s - x[0]) / step).astype(int), x.size - 2)
        t = (s - x[i])[..., None]
        v = ((c[0, i] * t + c[1, i]) * t + c[2, i]) * t + c[3, i]
        return np.exp(v[..., 0]), v[..., 1]

    def direct_log_coefficients(self, eps):
        eps = np.asarray(eps, dtype=float)
        a, b = self.flux_coefficients(eps)
        rate = b / (a * eps)
        s = np.log(eps)

        def log_a_eps(sv):
            e = np.exp(sv)
            return np.log(self.flux_coefficients(e)[0] * e)

        # step 2e-3 in ln(z - 1): resolves features of width ~0.05 (Luding's merging
        # function, m0 = 0.0111 in phi) to ~1e-7; rounding noise ~1e-12/2e-3
        hprime = five_point_derivative(log_a_eps, s, 2e-3)
        return rate, hprime


class PaperClosure(Closure):
    """The paper's closure, eq. m3 with eq. lgen and an equation of state.

    With ``eos="pressgen"`` this is eq. zgen, with closed-form R and h'.  With
    another EOS (``granlmp.analysis.theory.eos.EOS_BY_NAME``) T = (P/rho_c) f(z), f = z / Z(1/z),
    and A = (alpha l + d)^2 / l * f^(1/2) f'(z) / z, B = ((1 - r^2)/gamma) f^(3/2) / (z l)
    (eq. m3 divided by rho_c (P/rho_c)^(3/2)); derivatives by 5-point differences.
    The generic route is accurate for z - 1 > 1e-8 (the EOS functions take rho/rho_c).

    Parameters
    ----------
    restitution, gamma, alpha, diameter : floats
    eos : str
    """

    name = "paper"

    def __init__(self, restitution, gamma=GAMMA_PAPER, alpha=ALPHA_PAPER, diameter=1.0, eos="pressgen"):
        self.restitution, self.gamma, self.alpha, self.diameter = restitution, gamma, alpha, diameter
        self.eos = eos
        if eos == "pressgen":
            self.min_log_eps = -745.0
        # T -> 0 at close packing (Z diverges) for pressgen, tonks, luding: log variables
        self.log_variables = eos != "henderson"
        self.tabulated = eos == "measured"
        self.rate = (32.0 / (3.0 * diameter ** 2)) * (1.0 - restitution ** 2) / gamma
        self.dissipative = restitution < 1.0

    # eq. zgen's A and B (pressgen) in terms of eps = z - 1
    def _zgen_coefficients(self, eps):
        a, alpha = A_LGEN, self.alpha
        z = 1.0 + eps
        m = alpha * z * eps + SQRT_32_3 * (z - a)
        big_a = (z * z + 2 * z - 1) * m * m / ((z - a) * np.sqrt(eps) * z ** 1.5 * (z + 1) ** 2.5)
        big_b = self.rate * (z - a) / (z + 1) ** 1.5 * np.sqrt(eps / z)
        return big_a, big_b

    def _mean_free_path(self, eps):
        z = 1.0 + eps
        return self.diameter * z * eps / (SQRT_32_3 * (z - A_LGEN))

    def _f(self, eps):
        z = 1.0 + eps
        if self.eos == "pressgen":
            return z * eps / (z + 1.0)
        if self.eos == "measured":
            return z / eos_measured.compressibility_of_z(eps)
        return z / _eos.compressibility_of_z(self.eos, eps)

    def _f_prime(self, eps):
        return five_point_derivative(self._f, eps, derivative_step(eps, self.log_variables))

    def flux_coefficients(self, eps):
        eps = np.asarray(eps, dtype=float)
        if self.eos == "pressgen":
            return self._zgen_coefficients(eps)
        z = 1.0 + eps
        l = self._mean_free_path(eps)
        f = self._f(eps)
        k = (self.alpha * l + self.diameter) ** 2 / l
        big_a = k * np.sqrt(f) * self._f_prime(eps) / z
        big_b = ((1.0 - self.restitution ** 2) / self.gamma) * f ** 1.5 / (z * l)
        return big_a, big_b

    def temperature_factor(self, eps):
        return self._f(np.asarray(eps, dtype=float))

    def log_coefficients(self, eps):
        if self.eos != "pressgen":
            return super().log_coefficients(eps)
        a, alpha = A_LGEN, self.alpha
        eps = np.asarray(eps, dtype=float)
        z = 1.0 + eps
        m = alpha * z * eps + SQRT_32_3 * (z - a)
        q = z * z + 2 * z - 1
        rate = self.rate * (z - a) ** 2 * z * (z + 1) / (q * m * m)
        hprime = 0.5 + eps * ((2 * z + 2) / q + 2 * (alpha * (2 * z - 1) + SQRT_32_3) / m
                              - 1.0 / (z - a) - 1.5 / z - 2.5 / (z + 1))
        return rate, hprime
