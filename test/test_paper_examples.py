"""
Tier 1: the paper's worked examples, every printed intermediate.

The paper prints three decimals, so printed values are compared at 2e-3 (absolute, on
unit-sized screws) or 2e-3 relative. Screws whose sign the paper leaves free (``S_i``,
``Sigma_i``: only their axes are defined) are compared up to sign. Where the paper's
numbers contradict its own equations, the test asserts the contradiction, so that the
record in docs/paper_check.md is checked too.
"""

from grasp_friction_node import Grasp
from grasp_friction_node.screws import moment_about, reciprocal
import numpy as np
import pytest

PRINTED = 2e-3
R3 = np.sqrt(3) / 2


def close_up_to_sign(a, b, atol=PRINTED):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.allclose(a, b, atol=atol) or np.allclose(a, -b, atol=atol)


# --- Example 2: the cylinder ------------------------------------------------------------
P2 = np.array([[1.0, 0, 0], [-0.5, R3, 0], [-0.5, -R3, 0]])
N2 = -P2
X2 = np.array([0, 0, -10.0, 0, 0, 0])


@pytest.fixture
def ex2():
    return Grasp(P2, N2)


def test_example2_normal_screws(ex2):
    printed = [(-1, 0, 0, 0, 0, 0), (0.5, -0.866, 0, 0, 0, 0), (0.5, 0.866, 0, 0, 0, 0)]
    np.testing.assert_allclose(ex2.nu, printed, atol=PRINTED)
    assert np.allclose(reciprocal(ex2.nu, np.concatenate([0 * N2, N2], -1)), 1)   # eq. (1)


def test_example2_planes_meet_at_infinity_along_z(ex2):
    # normals parallel to one plane: p is the point at infinity of the z axis, u = (0, 0, 1)
    assert ex2.p[3] == 0
    assert close_up_to_sign(ex2.p[:3], [0, 0, 1], atol=1e-12)


def test_example2_xi(ex2):
    printed = [(0, 0, 1, 0, -1, 0), (0, 0, 1, 0.866, 0.5, 0), (0, 0, 1, -0.866, 0.5, 0)]
    np.testing.assert_allclose(ex2.xi, printed, atol=PRINTED)


def test_example2_sigma_and_s(ex2):
    sig = [(0, -1, 0, 0, 0, 0.5), (0.866, 0.5, 0, 0, 0, 0.5), (-0.866, 0.5, 0, 0, 0, 0.5)]
    S = [(0, 0, 1, 0, 2, 0), (0, 0, 1, -1.732, -1, 0), (0, 0, 1, 1.732, -1, 0)]
    for i in range(3):
        assert close_up_to_sign(ex2.Sigma[i], sig[i])
        assert close_up_to_sign(ex2.S[i], S[i])


def test_example2_eta_forces_match_but_printed_moments_contradict_eq8(ex2):
    printed = np.array([(0, 0.866, 0, 0, 0, -0.433), (-0.749, -0.433, 0, 0, 0, -0.749),
                        (0.749, -0.433, 0, 0, 0, -0.433)])
    np.testing.assert_allclose(ex2.eta[:, :3], printed[:, :3], atol=PRINTED)
    # eq. (8) puts eta_i in F_i: zero moment about p_i. Ours does; the printed ones do not.
    np.testing.assert_allclose(moment_about(ex2.eta, P2), 0, atol=1e-12)
    assert np.all(np.abs(moment_about(printed, P2)[:, 2]) > 0.4)
    np.testing.assert_allclose(ex2.eta[:, 5], 0.866, atol=PRINTED)


def test_example2_inner_products(ex2):
    np.testing.assert_allclose(reciprocal(X2, ex2.Sigma) * np.sign(ex2.Sigma[:, 5]), -5)
    np.testing.assert_allclose(reciprocal(X2, ex2.S), 0, atol=1e-12)
    np.testing.assert_allclose(np.abs(reciprocal(ex2.xi, ex2.Sigma)), 1.5)


def test_example2_friction_forces(ex2):
    printed = [(0, 0, -3.33, 0, 3.33, 0), (0, 0, -3.33, -2.883, -1.665, 0),
               (0, 0, -3.33, 2.883, -1.665, 0)]
    F = ex2.decompose(X2)
    np.testing.assert_allclose(F, printed, atol=5e-3)
    # exact values: a third of the weight each, x_i = -5 / 1.5
    np.testing.assert_allclose(F[:, 2], -10 / 3, rtol=1e-15)
    np.testing.assert_allclose(F.sum(axis=0), X2, atol=1e-14)


# --- Example 1: the polyhedron ----------------------------------------------------------
P1 = np.array([[0.0, 2, 5], [2, 0, 4], [2, 2, 0]])
N1 = np.eye(3)
X1 = 10 * np.array([-1, 0, -1, 0, 3, 0]) / np.sqrt(2)   # printed 10(-.707, 0, -.707; 0, 2.12, 0)


@pytest.fixture
def ex1():
    return Grasp(P1, N1)


def test_example1_given_screws(ex1):
    np.testing.assert_allclose(ex1.nu, [(1, 0, 0, 0, 5, -2), (0, 1, 0, -4, 0, 2),
                                        (0, 0, 1, 2, -2, 0)], atol=1e-14)
    np.testing.assert_allclose(ex1.p, [0, 0, 0, 1], atol=1e-14)


def test_example1_u_and_xi(ex1):
    u = [(0, 0.371, 0.928), (0.447, 0, 0.894), (0.707, 0.707, 0)]
    np.testing.assert_allclose(ex1.xi[:, :3], u, atol=PRINTED)
    np.testing.assert_allclose(ex1.xi[:, 3:], 0, atol=1e-14)     # lines through p = o


def test_example1_sigma_labels_and_a_typo(ex1):
    # The text says Sigma_1 passes through (p1, p2); the printed numbers are the lines
    # p2p3, p3p1, p1p2 (Theorem 1's Sigma_i(p_j) = Sigma_i(p_k) = 0), which we follow.
    # Sigma_2's z component is printed 0.982: the unit vector (p1 - p3)/|p1 - p3| has 0.928.
    printed = np.array([(0, 0.447, -0.894, -1.788, 1.788, 0.894),
                        (-0.371, 0, 0.982, 1.856, -1.856, 0.742),
                        (0.666, -0.666, -0.333, 2.664, 3.33, -1.332)])
    for i in (0, 2):
        assert close_up_to_sign(ex1.Sigma[i], printed[i], atol=5e-3)
    ok = np.array(printed[1])
    ok[2] = 0.928
    assert close_up_to_sign(ex1.Sigma[1], ok)
    assert not close_up_to_sign(ex1.Sigma[1], printed[1], atol=0.02)


def test_example1_s_are_the_axes(ex1):
    np.testing.assert_allclose(np.abs(ex1.S), np.hstack([np.eye(3), np.zeros((3, 3))]),
                               atol=1e-14)


def test_example1_eta_printed_values_contradict_eq8(ex1):
    printed = np.array([(0, -0.247, 0.53, 2.224, 0, 0), (0.297, 0, 0.744, 0, 2.629, 0),
                        (-0.331, 0.438, 0, 0, 0, 1.541)])
    eta = ex1.eta
    # eq. (8) literally, from the unit Sigma: our eta
    sig = ex1.Sigma
    for i, (j, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        want = N1[i] @ sig[k, :3] * sig[j] - N1[i] @ sig[j, :3] * sig[k]
        np.testing.assert_allclose(eta[i], want, atol=1e-14)
    np.testing.assert_allclose(moment_about(eta, P1), 0, atol=1e-13)
    # agreeing printed entries
    np.testing.assert_allclose(eta[0, [0, 1, 3, 4, 5]], printed[0, [0, 1, 3, 4, 5]], atol=5e-3)
    np.testing.assert_allclose(eta[1, [0, 1, 3, 5]], printed[1, [0, 1, 3, 5]], atol=5e-3)
    # eta_1[2]: 0.53 follows from the 0.982 typo (0.666 * 0.982 - 0.371 * 0.333); eq. (8)
    # gives 0.495. eta_2[2] has the wrong sign, eta_2[4] and eta_3 are off by 2-6 %.
    assert abs(eta[0, 2] - 0.495) < 1e-3
    assert abs(0.666 * 0.982 - 0.371 * 0.333 - printed[0, 2]) < 2e-3
    assert abs(eta[1, 2] + 0.745) < 1e-3
    assert abs(eta[1, 4] - 2.683) < 1e-3
    np.testing.assert_allclose(eta[2], [-0.3322, 0.4152, 0, 0, 0, 1.4948], atol=1e-4)
    # printed eta_1, eta_2 are not in F_i (non-zero moment about p_i); printed eta_3 is,
    # but uses the 0.982 typo as the coefficient [Omega nu_3|Sigma_2] (0.928 by eq. 8)
    assert np.all(np.abs(moment_about(printed[:2], P1[:2])).max(axis=1) > 0.05)
    sig_printed = np.array([(0, 0.447, -0.894), (-0.371, 0, 0.982)])
    np.testing.assert_allclose(printed[2, :3], 0.982 * sig_printed[0] + 0.894 * sig_printed[1],
                               atol=2e-3)
    np.testing.assert_allclose(eta[2], 0.9285 * sig[0] + 0.8944 * sig[1], atol=1e-4)


def test_example1_coefficients(ex1):
    x = reciprocal(X1, ex1.Sigma) / reciprocal(ex1.xi, ex1.Sigma)
    y = reciprocal(X1, ex1.S) / reciprocal(ex1.eta, ex1.S)
    np.testing.assert_allclose(x, [10.6, -12.3, -5.55], atol=0.03)     # as printed
    np.testing.assert_allclose(y[[0, 2]], 0, atol=1e-12)              # as printed
    # printed y_2 = -8.09; eq. (10) gives +7.906 (= 21.21 / 2.683, with the printed sign
    # of eta_2's z force flipped, and its moment 2.629 instead of 2.683)
    assert abs(y[1] - 7.9057) < 1e-4


def test_example1_friction_forces(ex1):
    F = ex1.decompose(X1)
    np.testing.assert_allclose(F.sum(axis=0), X1, atol=1e-13)
    # F_3 agrees with the print; F_1 = x_1 xi_1 and F_2 = x_2 xi_2 + y_2 eta_2 do not.
    np.testing.assert_allclose(F[2], [-3.92, -3.92, 0, 0, 0, 0], atol=0.01)
    np.testing.assert_allclose(F[0], 10.5775 * ex1.xi[0], atol=1e-3)
    np.testing.assert_allclose(F[0], [0, 3.928, 9.821, 0, 0, 0], atol=1e-3)
    np.testing.assert_allclose(F[1], [-3.1427, 0, -16.892, 0, 21.2132, 0], atol=1e-3)
    printed = np.array([(0, -3.71, 9.28, 0, 0, 0), (-7.9, 0, -17.07, 0, -21.2, 0),
                        (-3.92, -3.92, 0, 0, 0, 0)])
    # the printed parts do not add up to X, and the printed F_2 is not in F_2
    assert np.abs(printed.sum(axis=0) - X1).max() > 4
    assert np.abs(moment_about(printed[1], P1[1])).max() > 20
