import dataclasses

import numpy as np
import pytest

from moo.dynamics.vehicle import assemble, stage_values, static_state

G = 9.81
M, MB, MW, L = 40000.0, 1200.0, 1180.0, 7.0


@pytest.mark.parametrize("e", [0.0, 2.0, -3.5, 6.0])
def test_static_forces_carry_the_whole_weight(coach, e):
    vals = stage_values(coach, {}, 1)
    asm = assemble(coach, vals, 20.0, e)
    force, load = static_state(asm)
    force, load = -force[0], load[0]  # compression positive
    names = [el.name for el in coach.elements]
    R_f, R_r = M * G * (L + e) / (2 * L), M * G * (L - e) / (2 * L)  # DESIGN §6
    assert force[names.index("secondary-front")] == pytest.approx(R_f, rel=1e-9)
    assert force[names.index("secondary-rear")] == pytest.approx(R_r, rel=1e-9)
    for i in (1, 2):
        assert force[names.index(f"primary-{i}")] == pytest.approx((R_f + MB * G) / 2, rel=1e-9)
    for i in (3, 4):
        assert force[names.index(f"primary-{i}")] == pytest.approx((R_r + MB * G) / 2, rel=1e-9)
    assert load.sum() == pytest.approx((M + 2 * MB + 4 * MW) * G, rel=1e-12)
    assert load[0] == pytest.approx((R_f + MB * G) / 2 + MW * G, rel=1e-9)


def test_six_dof_primary_spring_carries_twice(six_dof):
    vals = stage_values(six_dof, {}, 1)
    force, load = static_state(assemble(six_dof, vals, 20.0, 2.0))
    names = [el.name for el in six_dof.elements]
    R_f = M * G * (L + 2.0) / (2 * L)
    assert -force[0, names.index("primary-front")] == pytest.approx(R_f + MB * G, rel=1e-9)
    assert load.sum() == pytest.approx((M + 2 * MB + 2 * MW) * G, rel=1e-12)


def test_matrices_are_symmetric_and_stiffness_by_hand(coach):
    vals = stage_values(coach, {"secondary.coil.d": np.array([0.05, 0.06])}, 2)
    asm = assemble(coach, vals, 20.0, 2.0)
    assert np.allclose(asm.K, np.swapaxes(asm.K, 1, 2))
    assert np.allclose(asm.C, np.swapaxes(asm.C, 1, 2))
    # Car-body bounce stiffness = both secondary elements (2 springs each).
    k1 = 80e9 * np.array([0.05, 0.06]) ** 4 / (8 * 0.2**3 * 10)
    iz = asm.dof_names.index("carbody.z")
    ith = asm.dof_names.index("carbody.theta")
    assert asm.K[:, iz, iz] == pytest.approx(2 * 2 * k1)
    # Pitch stiffness about the CG at x = e: Σ k·(x − e)².
    assert asm.K[:, ith, ith] == pytest.approx(2 * k1 * ((7 - 2) ** 2 + (-7 - 2) ** 2))
    assert asm.M[ith, ith] == 1.33e6


def test_delays_follow_the_wheelset_positions(coach):
    asm = assemble(coach, stage_values(coach, {}, 1), 25.0, 0.0)
    assert asm.delays == pytest.approx(np.array([0.0, 2.5, 14.0, 16.5]) / 25.0)
    flat = assemble(dataclasses.replace(coach, delays=False), stage_values(coach, {}, 1), 25.0, 0.0)
    assert np.all(flat.delays == 0)
