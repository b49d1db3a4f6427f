"""Eqs. (1)-(9) and (29) against the numbers verified independently (paper notes)."""
import math

import numpy as np
import pytest

from rbrc_cosim.model.parameters import parameter_values
from rbrc_cosim.model.plant import build_plant, modal_properties, optimal_passive_amd, structure_mck


def test_nominal_modal_frequencies_and_damping(four_storey):
    M, C, K, _ = structure_mck(four_storey, parameter_values(four_storey), with_amd=False)
    f, zeta = modal_properties(M, C, K)
    np.testing.assert_allclose(f, [2.000, 5.759, 8.823, 10.823], atol=6e-4)
    assert zeta[0] == pytest.approx(0.0096, abs=5e-5)


def test_eq29_optimal_passive_amd(four_storey):
    M, C, K, _ = structure_mck(four_storey, parameter_values(four_storey), with_amd=False)
    f, _ = modal_properties(M, C, K)
    ks, cs = optimal_passive_amd(2 * math.pi * f[0], 0.01)
    assert ks == pytest.approx(154.04, abs=0.01)
    assert cs == pytest.approx(2.473, abs=0.001)


def test_amd_and_control_force_conventions(four_storey):
    theta = parameter_values(four_storey)
    M, C, K, Tc = structure_mck(four_storey, theta)
    assert M[4, 4] == pytest.approx(0.04)          # μ = 1 % of four unit floor masses
    assert K[4, 4] == pytest.approx(160 * 0.04)
    assert Tc[:, 0].tolist() == [0, 0, 0, -1, 1]   # +x on the AMD, -x on the roof
    plant = build_plant(four_storey, theta)
    # ẍ_g enters every DOF with -1 (relative coordinates), scaled by √S0
    np.testing.assert_allclose(plant.B[5:, 0], -math.sqrt(0.01))
    # f_c / M_s row: the ideal actuator makes it a pure command feedthrough u / M_s
    P, D = plant.rows["fcn"]
    assert not P.any() and D[0, 0] == pytest.approx(1 / 0.04)


def test_matrices_structure_equals_shear_building(four_storey):
    """A structure given by M, C, K matrices gives the same plant as the shear building."""
    from rbrc_cosim.model.loading import builtin_text, parse_problem
    M, C, K, _ = structure_mck(four_storey, parameter_values(four_storey), with_amd=False)
    text = builtin_text("four-storey")
    start = text.index("[structure]")
    end = text.index("[amd]")
    mat = lambda X: "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in X) + "]"
    text = (text[:start] + f'[structure]\nkind = "matrices"\nM = {mat(M)}\nC = {mat(C)}\nK = {mat(K)}\n\n'
            + text[end:])
    # no uncertain structural parameters with given matrices
    text = text.replace('prior = { kind = "truncated-normal", cov = 0.05, lower = 0.0 }', "")
    text = text.replace('prior = { kind = "truncated-normal", cov = 0.20, lower = 0.0 }', "")
    p2 = parse_problem(text, "matrices")
    a = build_plant(four_storey, parameter_values(four_storey))
    b = build_plant(p2, parameter_values(p2))
    np.testing.assert_allclose(a.A, b.A, rtol=1e-12)
    np.testing.assert_allclose(a.Bc, b.Bc)
