"""Constants of the model and of the paper, each defined once.

The contract (:mod:`granlmp.scene`) keeps a leaf copy of :data:`RHO_CLOSE`;
tests/test_scene.py checks that the two are equal.
"""

import math

#: Close-packing density of disks of diameter d = 1, rho_c = 2 / (sqrt(3) d^2) [1/length^2].
RHO_CLOSE = 2.0 / math.sqrt(3.0)
#: Area fraction at close packing, pi / (2 sqrt 3).
AREA_FRACTION_CLOSE = math.pi / (2.0 * math.sqrt(3.0))
#: The paper's best constants for the full equation (Sec. II E): gamma = 2.26, alpha = 1.15.
GAMMA_PAPER = 2.26
ALPHA_PAPER = 1.15
#: The paper's dense-limit decay length xi = 1.06 d (1 - r^2)^(-1/2) (Sec. II C, Fig. 2).
DENSE_PREFACTOR_PAPER = 1.06
#: The paper's dilute-limit decay length eta = 0.542 d (1 - r^2)^(-1/2) (Sec. II D, Fig. 3).
DILUTE_PREFACTOR_PAPER = 0.542
#: The alpha of the dilute limit alone, alpha = c' (64 / 3 gamma)^(1/2) with gamma = 2.26.
ALPHA_DILUTE_PAPER = 1.67
#: The paper's temperature drop over one mean free path next to the heated wall in the dilute
#: gas: "approximately 15%" (Sec. III, Fig. 6), relative to the temperature at the wall.
TEMPERATURE_DROP_PAPER = 0.15
#: Hard disks order from this area fraction on: the fluid-solid transition of Alder &
#: Wainwright (Phys. Rev. 127, 359 (1962)) lies near it, and Bernard & Krauth (Phys. Rev.
#: Lett. 107, 155704 (2011)) put the coexistence of the fluid with the hexatic phase at 0.700
#: to 0.716.  Denser than this no fluid equation of state or closure applies.
FREEZING_AREA_FRACTION = 0.700
#: :data:`FREEZING_AREA_FRACTION` as rho/rho_c, 0.772.
FREEZING_DENSITY_RATIO = FREEZING_AREA_FRACTION / AREA_FRACTION_CLOSE


def close_packing_density(diameter: float = 1.0) -> float:
    """rho_c = 2 / (sqrt(3) d^2) [1/length^2]."""
    return RHO_CLOSE / diameter ** 2
