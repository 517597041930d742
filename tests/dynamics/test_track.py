import numpy as np
import pytest
from scipy.integrate import quad

from moo.dynamics.track import FRA_AV_CM2, track_spectrum


def test_two_corner_presets_seed_003_table_1():
    assert track_spectrum("two-corner", 4).A == 2.39e-5
    assert track_spectrum("two-corner", 5).A == 9.35e-6
    assert track_spectrum("two-corner", 6).A == 1.5e-6
    low = track_spectrum("two-corner", preset="german-low")
    assert (low.A, low.omega1, low.omega2) == (4.032e-7, 0.0206, 0.8246)


def test_temporal_conversion_preserves_variance():
    # σ² = ∫ S_r(Ω) dΩ has the closed form A·Ω₂·π / (2·Ω₁·(Ω₁ + Ω₂)) for the two-corner
    # spectrum; the per-hertz temporal PSD at any speed must integrate to the same value.
    sp = track_spectrum("two-corner", 4)
    A, o1, o2 = sp.A, sp.omega1, sp.omega2
    exact = A * o2 * np.pi / (2 * o1 * (o1 + o2))
    for v in (15.0, 55.0):
        var = quad(lambda f: sp.temporal_psd_hz(f, v), 0, np.inf, limit=400)[0]
        assert var == pytest.approx(exact, rel=1e-6)


def test_fra_formula_and_class_order():
    sp = track_spectrum("fra", 6)
    W = 0.3
    assert sp.spatial_psd(W) == pytest.approx(0.25 * 0.0339e-4 * 0.8245**2 / (W**2 * (W**2 + 0.8245**2)))
    values = [track_spectrum("fra", c).spatial_psd(W) for c in sorted(FRA_AV_CM2)]
    assert all(a > b for a, b in zip(values, values[1:]))  # higher class, better track


@pytest.mark.parametrize("args", [("two-corner", 7, None), ("two-corner", None, "swiss"),
                                  ("fra", 0, None), ("fra", 7, None), ("iso8608", 1, None)])
def test_unknown_class_or_model_is_a_clear_error(args):
    with pytest.raises(ValueError, match="expected"):
        track_spectrum(*args)
