import numpy as np
import pytest

from moo.dynamics.springs import bergstrasser_factor, coil_rate, shear_stress_per_force, wahl_factor

# Stress correction factors as tabulated in spring-design texts (Shigley; Wahl 1963).
WAHL = {4: 1.404, 6: 1.253, 8: 1.184, 10: 1.145}
BERGSTRASSER = {4: 1.385, 6: 1.238, 8: 1.172, 10: 1.135}


@pytest.mark.parametrize("C", [4, 6, 8, 10])
def test_stress_factors_match_tables(C):
    assert wahl_factor(C) == pytest.approx(WAHL[C], abs=6e-4)
    assert bergstrasser_factor(C) == pytest.approx(BERGSTRASSER[C], abs=6e-4)


def test_factors_tend_to_one_for_slender_springs():
    assert wahl_factor(1e4) == pytest.approx(1.0, abs=1e-3)
    assert bergstrasser_factor(1e4) == pytest.approx(1.0, abs=1e-3)


def test_rate_equals_torsion_of_the_wire():
    # Independent derivation: a coil is a torsion bar of length πDn; axial deflection
    # δ = θ·D/2 with twist θ = T·l/(G·J), T = F·D/2, J = πd⁴/32.
    d, D, n, G = 0.053, 0.2, 10, 80e9
    length, J = np.pi * D * n, np.pi * d**4 / 32
    F = 1.0
    delta = (F * D / 2) * length / (G * J) * D / 2
    assert coil_rate(d, D, n, G) == pytest.approx(F / delta, rel=1e-12)


def test_shear_stress_uncorrected_torsion():
    # τ = T·r/J for the straight wire, times the correction factor.
    d, D, F = 0.05, 0.2, 1e5
    tau_torsion = (F * D / 2) * (d / 2) / (np.pi * d**4 / 32)
    assert F * shear_stress_per_force(d, D, "wahl") == pytest.approx(tau_torsion * wahl_factor(D / d))
    assert F * shear_stress_per_force(d, D, "bergstrasser") == pytest.approx(
        tau_torsion * bergstrasser_factor(D / d))
