"""Helical coil springs: rate, stress correction factor and shear stress per unit force."""

from __future__ import annotations

import numpy as np


def coil_rate(wire_diameter, coil_diameter, active_coils, shear_modulus):
    """Axial rate of a helical compression spring, k = G d⁴ / (8 D³ n_a).

    Parameters
    ----------
    wire_diameter : array_like
        d, m.
    coil_diameter : array_like
        Mean coil diameter D, m.
    active_coils : array_like
        Number of active coils n_a.
    shear_modulus : array_like
        G, Pa.

    Returns
    -------
    ndarray
        Rate in N/m.
    """
    d = np.asarray(wire_diameter, dtype=float)
    return shear_modulus * d**4 / (8.0 * np.asarray(coil_diameter, float) ** 3 * active_coils)


def wahl_factor(spring_index):
    """Wahl stress correction factor K = (4C − 1)/(4C − 4) + 0.615/C."""
    c = np.asarray(spring_index, dtype=float)
    return (4.0 * c - 1.0) / (4.0 * c - 4.0) + 0.615 / c


def bergstrasser_factor(spring_index):
    """Bergsträsser stress correction factor K = (4C + 2)/(4C − 3)."""
    c = np.asarray(spring_index, dtype=float)
    return (4.0 * c + 2.0) / (4.0 * c - 3.0)


STRESS_FACTORS = {"wahl": wahl_factor, "bergstrasser": bergstrasser_factor}


def shear_stress_per_force(wire_diameter, coil_diameter, factor="wahl"):
    """Corrected shear stress per unit axial force, s = K(C)·8D/(π d³), in Pa/N.

    Parameters
    ----------
    wire_diameter, coil_diameter : array_like
        d and D, m.
    factor : {"wahl", "bergstrasser"}
        Stress correction factor.
    """
    d = np.asarray(wire_diameter, dtype=float)
    D = np.asarray(coil_diameter, dtype=float)
    k = STRESS_FACTORS[factor](D / d)
    return k * 8.0 * D / (np.pi * d**3)
