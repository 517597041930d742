"""Time-domain Monte Carlo cross-check of the spectral metrics of one design (``moo verify``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .design import assembled, design_vector
from .dynamics.timedomain import track_inputs, vehicle_rms
from .dynamics.vehicle import static_state
from .evaluation import evaluate


def verify_design(spec, design, samples=4, seed=1, duration=100.0, dt=1e-4, settle=20.0):
    """Compare the spectral metrics of a design with a time-domain simulation.

    The simulated track carries the spectrum's content inside the problem's analysis band
    only, so both routes integrate the same band.

    Parameters
    ----------
    spec : ProblemSpec
        The problem (vehicle, operating condition, analysis band).
    design : dict[str, float]
        Design variable name → value, SI units; every variable of the problem.
    samples : int
        Track realisations (random phases), simulated together.
    seed : int
        Seed of the phases.
    duration : float
        Period of the synthesised track and length of the recorded window, s
        (line spacing 1/duration Hz).
    dt : float
        Time step, s. The first-order hold attenuates a line at f by sinc²(f·dt). The
        contact force, a small difference k_H·(z_w − r), is the most sensitive output:
        its σ comes out low by about 0.12 % at 1e-4 s for the coach-20m baseline
        (11 % at 1e-3 s; the error scales as dt²), which sets the default.
    settle : float
        Least simulated time from rest before the recorded window, s; extended until the
        slowest pole has decayed by e^−25 for lightly damped designs.

    Returns
    -------
    DataFrame
        Columns ``metric, spectral, simulated, rel_diff`` (rel_diff = simulated/spectral − 1)
        for ``a_rms@`` and ``aw@`` every point (m/s²), ``travel_rms@`` every element (m)
        and ``sigma_dP@`` every contact (N).
    """
    vehicle, op = spec.vehicle, spec.operating
    x = design_vector(spec, design)[None, :]
    row = evaluate(spec, x).iloc[0]
    asm, _ = assembled(spec, x)
    _, contact_load = static_state(asm)
    r = track_inputs(op.spectrum(), op.speed, spec.analysis.band, duration, dt, asm.delays,
                     np.random.default_rng(seed), samples)
    sim = vehicle_rms(asm.M, asm.C[0], asm.K[0], asm.inputs, asm.contact_rows, asm.contact_stiffness,
                      asm.point_rows, asm.element_rows, r, dt, int(round(settle / dt)))

    rows = []
    for j, p in enumerate(vehicle.points):
        rows.append((f"a_rms@{p}", row[f"a_rms@{p}"], sim["a_rms"][j]))
        rows.append((f"aw@{p}", row[f"aw@{p}"], sim["aw"][j]))
    for j, e in enumerate(vehicle.elements):
        rows.append((f"travel_rms@{e.name}", row[f"travel_rms@{e.name}"], sim["travel_rms"][j]))
    for j, c in enumerate(vehicle.contacts):
        # unloading = 3·σ(ΔP)/P_static, so σ(ΔP) = unloading·P_static/3.
        sigma = row[f"unloading@{c.name}"] * contact_load[0, j] / 3.0
        rows.append((f"sigma_dP@{c.name}", sigma, sim["sigma_dP"][j]))
    df = pd.DataFrame(rows, columns=["metric", "spectral", "simulated"])
    df["rel_diff"] = df["simulated"] / df["spectral"] - 1.0
    return df
