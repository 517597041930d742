"""The modal (pole–residue) frequency response against a direct solve, and robustness."""

import numpy as np
from conftest import random_designs

from moo.dynamics.grid import gauss_log_grid
from moo.dynamics.metrics import evaluate_vehicle
from moo.dynamics.response import direct_response, frequency_response
from moo.dynamics.track import track_spectrum
from moo.dynamics.vehicle import assemble, stage_values


def _outputs(asm):
    out = np.vstack([asm.point_rows, asm.element_rows, asm.contact_rows])
    feed = np.zeros((len(out), len(asm.contact_rows)))
    feed[-len(asm.contact_rows):] = -np.eye(len(asm.contact_rows))
    return out, feed


def test_modal_form_equals_a_solve_per_line(coach):
    vals = stage_values(coach, random_designs(40, seed=3), 40)
    asm = assemble(coach, vals, 20.0, 2.0)
    out, feed = _outputs(asm)
    grid = gauss_log_grid((0.5, 80.0), 200)
    H, _, _ = frequency_response(asm.M, asm.C, asm.K, asm.inputs, asm.delays, out, feed, grid)
    omega = np.broadcast_to(2 * np.pi * grid.f, (40, len(grid.f)))
    E = np.broadcast_to(np.exp(-1j * np.outer(asm.delays, 2 * np.pi * grid.f)), (40, 4, len(grid.f)))
    # Reference: Z(ω) = K − ω²M + iωC solved at every line, outputs taken from the solution.
    ref = direct_response(asm.M, asm.C, asm.K, asm.inputs, E, out, omega) + feed @ E
    assert np.max(np.abs(H - ref) / np.max(np.abs(ref), axis=2, keepdims=True)) < 1e-9


def test_naive_inverse_agrees_for_one_design(coach):
    # The reference of the benchmark: numpy.linalg.inv(Z) at each line.
    vals = stage_values(coach, {}, 1)
    asm = assemble(coach, vals, 30.0, 1.0)
    out, feed = _outputs(asm)
    f = np.array([0.7, 1.3, 5.0, 17.0, 60.0])
    H, _, _ = frequency_response(asm.M, asm.C, asm.K, asm.inputs, asm.delays, out, feed,
                                 gauss_log_grid((0.5, 80), 8).__class__(f, np.ones_like(f)))
    for j, fj in enumerate(f):
        w = 2 * np.pi * fj
        Z = asm.K[0] - w**2 * asm.M + 1j * w * asm.C[0]
        e = np.exp(-1j * w * asm.delays)
        y = out @ (np.linalg.inv(Z) @ (asm.inputs @ e)) + feed @ e
        assert np.allclose(H[0, :, j], y, rtol=1e-9, atol=0)


def test_bad_designs_are_flagged_and_do_not_touch_the_rest(coach):
    sp = track_spectrum("two-corner", 4)
    good = random_designs(5, seed=4)
    batch = {k: np.concatenate([v[:2], [v[2]], v[3:]]) for k, v in good.items()}
    # Design 2: negative primary damping (unstable); design 3: a spring of zero stiffness.
    batch["primary.damping"][2] = -4e5
    vals = stage_values(coach, batch, 5)
    vals["secondary"]["element_stiffness"] = vals["secondary"]["element_stiffness"].copy()
    vals["secondary"]["element_stiffness"][3] = 0.0
    vals["secondary"]["spring_rate"] = vals["secondary"]["spring_rate"].copy()
    vals["secondary"]["spring_rate"][3] = 0.0
    m, valid, reason = evaluate_vehicle(coach, vals, 20.0, 2.0, sp)
    assert list(valid) == [True, True, False, False, True]
    assert reason[2].startswith("unstable: pole at +")
    assert reason[3] != ""
    alone = {k: v[[0, 1, 4]] for k, v in good.items()}
    m_alone, ok, _ = evaluate_vehicle(coach, stage_values(coach, alone, 3), 20.0, 2.0, sp)
    assert ok.all()
    for k in m:
        assert np.allclose(m[k][[0, 1, 4]], m_alone[k], rtol=1e-12, equal_nan=False), k


def test_batch_order_and_chunking_do_not_change_results(coach):
    sp = track_spectrum("two-corner", 4)
    d = random_designs(50, seed=5)
    m1, _, _ = evaluate_vehicle(coach, stage_values(coach, d, 50), 20.0, 2.0, sp, chunk=7)
    m2, _, _ = evaluate_vehicle(coach, stage_values(coach, d, 50), 20.0, 2.0, sp, chunk=64)
    for k in m1:
        assert np.allclose(m1[k], m2[k], rtol=1e-12), k


def test_a_design_evaluates_to_the_same_bits_in_any_batch():
    # Serial and parallel runs split populations differently; fronts must be identical.
    from moo.bench import random_designs as problem_designs
    from moo.evaluation import as_spec, evaluate_arrays

    spec = as_spec("problems/younesian2009.toml")
    X = problem_designs(spec, 120, 3)
    whole = evaluate_arrays(spec, X).metrics
    first = evaluate_arrays(spec, X[:47]).metrics
    rest = evaluate_arrays(spec, X[47:], chunk=13).metrics
    for k in whole:
        assert np.array_equal(whole[k], np.concatenate([first[k], rest[k]])), k
