"""Exact discretisations of damperml.lti against independent facts: closed forms of scalar and
diagonal systems, quadrature of the defining integrals, and a change of basis."""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from damperml import lti

# a lightly damped oscillator with a fast real mode: not normal, eigenvalues spread over 3 decades
A3 = np.array([[0.0, 1.0, 0.0], [-40.0, -1.5, 2.0], [0.0, 0.0, -300.0]])


def test_zoh_of_a_scalar_system_is_the_closed_form():
    """x' = a x + b u, u held: Phi = e^{a dt}, Gamma = b (e^{a dt} - 1) / a."""
    for a, b, dt in ((-3.0, 2.0, 0.1), (0.7, -1.5, 0.05), (-400.0, 1.0, 1e-3)):
        phi, gamma = lti.zoh([[a]], [[b]], dt)
        assert phi.shape == gamma.shape == (1, 1)
        np.testing.assert_allclose(phi[0, 0], math.exp(a * dt), rtol=1e-14)
        np.testing.assert_allclose(gamma[0, 0], b * math.expm1(a * dt) / a, rtol=1e-13)


def test_zoh_gamma_equals_quadrature_and_steps_a_held_input_exactly():
    b = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, -2.0]])
    dt = 0.02
    phi, gamma = lti.zoh(A3, b, dt)
    want = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(A3 * s) @ b, 0.0, dt,
                                    epsabs=1e-15, epsrel=1e-12)[0]
    np.testing.assert_allclose(phi, scipy.linalg.expm(A3 * dt), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gamma, want, rtol=1e-9, atol=1e-14)
    # ten steps of the held input are the solution of the ODE with that input
    x0, u = np.array([0.1, -0.2, 0.3]), np.array([1.0, -0.5])
    x = x0
    for _ in range(10):
        x = phi @ x + gamma @ u
    sol = scipy.integrate.solve_ivp(lambda t, y: A3 @ y + b @ u, (0.0, 10 * dt), x0,
                                    method="Radau", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(x, sol.y[:, -1], rtol=1e-8, atol=1e-11)


def test_van_loan_of_a_scalar_system_is_the_closed_form():
    """x' = a x + w, E[w w'] = q delta: Qd = q (e^{2 a dt} - 1) / (2 a)."""
    for a, q, dt in ((-1.0, 2.0, 0.5), (-250.0, 3.0, 1e-3), (0.3, 1.0, 0.2)):
        phi, qd = lti.van_loan([[a]], [[q]], dt)
        np.testing.assert_allclose(phi[0, 0], math.exp(a * dt), rtol=1e-14)
        np.testing.assert_allclose(qd[0, 0], q * math.expm1(2 * a * dt) / (2 * a), rtol=1e-12)


def test_van_loan_qd_equals_quadrature_of_the_noise_propagation():
    """Qd = int_0^dt e^{A s} BQB e^{A' s} ds by adaptive quadrature; symmetric; linear in BQB."""
    bq = np.array([[0.0, 0.0], [1.0, 0.2], [0.0, 3.0]])
    bqb = bq @ np.diag([3.0, 0.5]) @ bq.T
    dt = 0.01
    phi, qd = lti.van_loan(A3, bqb, dt)

    def integrand(s):
        e = scipy.linalg.expm(A3 * s)
        return e @ bqb @ e.T

    want = scipy.integrate.quad_vec(integrand, 0.0, dt, epsabs=1e-16, epsrel=1e-12)[0]
    np.testing.assert_allclose(phi, scipy.linalg.expm(A3 * dt), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(qd, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    assert np.array_equal(qd, qd.T)
    _, qd2 = lti.van_loan(A3, 4.0 * bqb, dt)
    np.testing.assert_allclose(qd2, 4.0 * qd, rtol=1e-12, atol=1e-18)


def test_hold_integrals_match_the_closed_form_integrals():
    """Phi = e^{ah} and P_k = int_0^h e^{a(h-t)} (t/h)^k dt = h sum_j (ah)^j k! / (j+k+1)!
    (the exponential's series integrated term by term against the Beta integral), on a
    diagonal A and on the same A in another basis (the propagators transform as A does)."""
    a = np.array([-400.0, -3.0, 0.5, 25.0])
    h = 1.25e-3
    Phi, P0, P1, P2 = lti.hold_integrals(np.diag(a), h)
    series = [h * sum((a * h) ** j * math.factorial(k) / math.factorial(j + k + 1)
                      for j in range(40)) for k in range(3)]
    for got, want in ((Phi, np.exp(a * h)), (P0, series[0]), (P1, series[1]), (P2, series[2])):
        np.testing.assert_allclose(np.diag(got), want, rtol=1e-12)
        assert np.abs(got - np.diag(np.diag(got))).max() == 0.0
    T = np.random.default_rng(0).normal(size=(4, 4)) + 3 * np.eye(4)
    Ti = np.linalg.inv(T)
    for got, want in zip(lti.hold_integrals(T @ np.diag(a) @ Ti, h), (Phi, P0, P1, P2)):
        np.testing.assert_allclose(got, T @ want @ Ti, rtol=1e-8, atol=1e-12 * np.abs(want).max())


def test_hold_integrals_equal_quadrature_and_agree_with_zoh():
    """P_k = int_0^h e^{A(h-t)} (t/h)^k dt by quadrature on a non-normal A; P0 B is zoh's
    Gamma; a quadratic forcing is stepped exactly (against a tight Radau solution)."""
    h = 4e-3
    Phi, P0, P1, P2 = lti.hold_integrals(A3, h)
    for k, got in enumerate((P0, P1, P2)):
        want = scipy.integrate.quad_vec(
            lambda t, k=k: scipy.linalg.expm(A3 * (h - t)) * (t / h) ** k, 0.0, h,
            epsabs=1e-16, epsrel=1e-12)[0]
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    b = np.array([[1.0], [0.0], [-2.0]])
    phi_z, gamma = lti.zoh(A3, b, h)
    np.testing.assert_allclose(Phi, phi_z, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(P0 @ b, gamma, rtol=1e-12, atol=1e-16)
    x0 = np.array([0.01, 0.2, -0.1])
    w = [np.array([1.0, 0.0, 2.0]), np.array([-3.0, 1.0, 0.0]), np.array([0.5, 4.0, -1.0])]
    x1 = Phi @ x0 + P0 @ w[0] + P1 @ w[1] + P2 @ w[2]
    sol = scipy.integrate.solve_ivp(
        lambda t, y: A3 @ y + w[0] + w[1] * t / h + w[2] * (t / h) ** 2, (0.0, h), x0,
        method="Radau", rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(x1, sol.y[:, -1], rtol=1e-9, atol=1e-13)


@pytest.mark.parametrize("fn, args", [(lti.zoh, ([[-1.0]], [[1.0]])),
                                      (lti.van_loan, ([[-1.0]], [[1.0]])),
                                      (lti.hold_integrals, ([[-1.0]],))])
@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_discretisations_reject_a_bad_step(fn, args, dt):
    with pytest.raises(ValueError, match="dt_s"):
        fn(*args, dt)
