"""Vertical track irregularity spectra (one-sided, DESIGN §5).

Spatial PSDs S_r(Ω) are in m²/(rad/m) with Ω in rad/m. ``temporal_psd_hz`` turns one
into the per-hertz temporal PSD seen by a vehicle at speed v:
S(f) = 2π · S_r(Ω = ω/v) / v, ω = 2πf.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Two-corner presets: (A in m²·rad/m, Ω₁, Ω₂ in rad/m). Seed 003 Table 1 and the
# German high-speed spectra.
TWO_CORNER_PRESETS = {
    "4": (2.39e-5, 0.0206, 0.825),
    "5": (9.35e-6, 0.0206, 0.825),
    "6": (1.5e-6, 0.0206, 0.825),
    "german-low": (4.032e-7, 0.0206, 0.8246),
    "german-high": (1.080e-6, 0.0206, 0.8246),
}

# US FRA vertical profile (seed 000): A_v in cm²·rad/m for classes 1..6.
FRA_AV_CM2 = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
FRA_K = 0.25
FRA_OMEGA_C = 0.8245  # rad/m


@dataclass(frozen=True)
class TrackSpectrum:
    """A vertical irregularity spectrum.

    Parameters
    ----------
    model : {"two-corner", "fra"}
        Spectrum family.
    A : float
        Roughness coefficient, m²·rad/m.
    omega1, omega2 : float
        Corner spatial frequencies, rad/m (``fra``: omega2 is Ω_c, omega1 unused).
    label : str
        Human-readable name ("two-corner class 4").
    """

    model: str
    A: float
    omega1: float
    omega2: float
    label: str = ""

    def spatial_psd(self, Omega):
        """S_r(Ω) in m²/(rad/m), Ω in rad/m."""
        W = np.asarray(Omega, dtype=float)
        if self.model == "two-corner":
            return self.A * self.omega2**2 / ((W**2 + self.omega1**2) * (W**2 + self.omega2**2))
        return FRA_K * self.A * self.omega2**2 / (W**2 * (W**2 + self.omega2**2))

    def temporal_psd_hz(self, f, speed):
        """Per-hertz temporal PSD S(f), m²/Hz, at vehicle speed ``speed`` (m/s)."""
        omega = 2 * np.pi * np.asarray(f, dtype=float)
        return 2 * np.pi * self.spatial_psd(omega / speed) / speed


def track_spectrum(model, track_class=None, preset=None):
    """Build a spectrum from its family and class (or named preset).

    Parameters
    ----------
    model : {"two-corner", "fra"}
    track_class : int, optional
        ``two-corner``: 4, 5, 6; ``fra``: 1..6. Higher is better track.
    preset : str, optional
        ``two-corner`` only: "german-low" or "german-high" (instead of a class).

    Raises
    ------
    ValueError
        Unknown family, class or preset, naming what is accepted.
    """
    if model == "two-corner":
        key = preset if preset is not None else str(track_class)
        if key not in TWO_CORNER_PRESETS:
            raise ValueError(
                f"two-corner track: unknown {'preset' if preset else 'class'} {key!r}; "
                f"expected class 4, 5, 6 or preset 'german-low', 'german-high'"
            )
        A, o1, o2 = TWO_CORNER_PRESETS[key]
        label = f"two-corner {'class ' + key if preset is None else key}"
        return TrackSpectrum("two-corner", A, o1, o2, label)
    if model == "fra":
        if preset is not None:
            raise ValueError(f"fra track: presets are not defined (got {preset!r}); give a class 1..6")
        if track_class not in FRA_AV_CM2:
            raise ValueError(f"fra track: unknown class {track_class!r}; expected an integer 1..6")
        return TrackSpectrum("fra", FRA_AV_CM2[track_class] * 1e-4, 0.0, FRA_OMEGA_C,
                             f"FRA class {track_class}")
    raise ValueError(f"unknown track model {model!r}; expected 'two-corner' or 'fra'")
