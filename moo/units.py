"""Display units: the one table of how SI values are shown to engineers (MPa, mm).

Everything is computed and stored in SI; the CLI, the reports and the service's page
show stresses in MPa and lengths in mm through this module.
"""

from __future__ import annotations

import numpy as np

from .dynamics.metrics import metric_unit

# SI unit of a metric → (unit shown, scale from SI).
DISPLAY = {"Pa": ("MPa", 1e-6), "m": ("mm", 1e3)}


def display_unit(metric):
    """(unit, scale) a metric is shown in: MPa for stresses, mm for lengths, else SI."""
    unit = metric_unit(metric)
    return DISPLAY.get(unit, (unit, 1.0))


def shown(metric, values):
    """Metric values (SI) in their display unit."""
    return np.asarray(values, dtype=float) * display_unit(metric)[1]


def format_value(metric, value, digits=4):
    """A metric value with its display unit ('708.2 MPa'); dimensionless values bare."""
    unit, scale = display_unit(metric)
    text = f"{value * scale:.{digits}g}"
    return text if unit == "-" else f"{text} {unit}"


def unit_text(unit):
    """A design-variable unit as printed: 'N s/m' → 'N·s/m'; '' → '-'."""
    return unit.strip().replace("*", "·").replace(" ", "·") if unit and unit.strip() else "-"
