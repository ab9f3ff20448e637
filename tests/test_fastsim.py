"""FASTSIM against Kalker's linear theory at small creepage, the simplified theory's strip solution
in partial slip (a creep stiffness off by 1 % fails it) and mu N at large; Kalker's table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from damperml.sim.fastsim import (
    KALKER_POISSON,
    fastsim,
    fastsim_kernel,
    kalker_coefficients,
    kalker_linear,
)

G, NU, MU, N = 82.0e9, 0.28, 0.3, 50e3
SHAPES = [(6e-3, 4.4e-3), (3e-3, 6e-3), (2e-3, 8e-3), (9e-3, 1.5e-3)]
"""(a, b) [m]: a wheel tread, a wide tread patch, a conformal strip, a long flange patch."""


@pytest.mark.parametrize("a, b", SHAPES)
def test_small_creepage_gives_kalkers_linear_theory(a, b):
    for xi, eta, phi in ((1e-6, 0.0, 0.0), (0.0, 1e-6, 0.0), (0.0, 0.0, 1e-4)):
        fx, fy, _ = fastsim(xi, eta, phi, a, b, N, MU, G, NU)
        fx_lin, fy_lin = kalker_linear(xi, eta, phi, a, b, G, NU)
        # the 20 x 20 midpoint grid integrates the adhesion tractions to O(1/(2 n^2))
        assert fx == pytest.approx(fx_lin, rel=3e-3, abs=1e-9 * (abs(fy_lin) + 1.0))
        assert fy == pytest.approx(fy_lin, rel=3e-3, abs=1e-9 * (abs(fx_lin) + 1.0))


def test_spin_alone_pushes_laterally_against_its_sense():
    _, fy, mz = fastsim(0.0, 0.0, 0.05, 6e-3, 4.4e-3, N)
    assert fy < 0.0  # F_y = -G (ab)^1.5 C23 phi for small spin
    assert mz < 0.0  # and a moment that opposes the spin


@pytest.mark.parametrize("a, b", SHAPES)
def test_large_creepage_saturates_at_mu_n_against_the_slip(a, b):
    for xi, eta in ((0.05, 0.0), (0.0, -0.05), (0.3, 0.4), (-0.4, 0.3)):
        fx, fy, _ = fastsim(xi, eta, 0.0, a, b, N, MU, G, NU)
        # (the first element of each strip, where the bound is ~0, may still adhere: 1e-8)
        assert math.hypot(fx, fy) == pytest.approx(MU * N, rel=1e-6)
        # full slip without spin: the force opposes the rigid slip (xi, eta), to within 5 mrad
        # (the elastic release along the strips still tilts it by C11/C22)
        cos_angle = (fx * xi + fy * eta) / (math.hypot(fx, fy) * math.hypot(xi, eta))
        assert cos_angle == pytest.approx(-1.0, abs=1.25e-5)


def test_saturated_force_turns_to_the_creepage_sooner_than_with_radial_return():
    # a/b = 0.5: C11/C22 = 1.2. In partial slip the force follows (C11 xi, C22 eta), the linear
    # theory; at saturation it must oppose the creepage. Kalker's radial return gets there
    # slowly (its implied slip is not opposite to the traction); the flexibility-metric step
    # 3-4 times sooner
    a, b = 3e-3, 6e-3
    angle = math.atan2(0.8, 0.6)

    def direction_error(k, radial_return):
        fx, fy, _ = fastsim(0.6 * k, 0.8 * k, 0.0, a, b, N, radial_return=radial_return)
        return abs(math.atan2(-fy, -fx) - angle)

    c11, c22, _ = kalker_coefficients(a / b, NU)
    linear = abs(math.atan2(0.8 * c22, 0.6 * c11) - angle)
    assert direction_error(1e-5, False) == pytest.approx(linear, rel=1e-3)
    assert direction_error(0.1, False) < 2e-3
    assert direction_error(0.1, True) > 3e-3
    assert direction_error(0.03, False) < 0.6 * direction_error(0.03, True)


def test_slip_step_leaves_the_linear_limit_alone():
    for xi, eta, phi in ((1e-6, 2e-6, 0.0), (3e-7, -1e-6, 1e-3)):
        new = fastsim(xi, eta, phi, 6e-3, 4.4e-3, N)
        old = fastsim(xi, eta, phi, 6e-3, 4.4e-3, N, radial_return=True)
        assert new == pytest.approx(old, rel=1e-9)


def test_force_grows_monotonically_and_concavely_to_saturation():
    xis = np.geomspace(1e-6, 0.05, 40)
    fx = np.array([-fastsim(x, 0.0, 0.0, 6e-3, 4.4e-3, N)[0] for x in xis])
    # monotone up to the rounding of a sum of 400 cell forces once saturated (~1e-12 mu N)
    assert np.all(np.diff(fx) >= -1e-10 * MU * N)
    slope = np.diff(fx) / np.diff(xis)
    assert np.all(np.diff(slope) <= 1e-6 * slope[0])  # the slip zone only grows
    assert fx[-1] == pytest.approx(MU * N, rel=1e-12)


def test_no_creep_force_without_creepage_and_no_energy_gain():
    assert fastsim(0.0, 0.0, 0.0, 6e-3, 4.4e-3, N) == (0.0, 0.0, 0.0)
    assert fastsim(1e-3, 1e-3, 1.0, 6e-3, 4.4e-3, 0.0) == (0.0, 0.0, 0.0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        xi, eta = rng.normal(0.0, 2e-3, 2)
        phi = rng.normal(0.0, 1.0)
        fx, fy, mz = fastsim(xi, eta, phi, 6e-3, 4.4e-3, N)
        # the work of the tractions on the rigid slip is what friction dissipates: never > 0
        power = fx * xi + fy * eta + mz * phi
        scale = MU * N * (abs(xi) + abs(eta) + 6e-3 * abs(phi))
        assert power <= 1e-3 * scale


def test_grid_refinement_converges():
    coarse = np.array(fastsim(4e-4, 6e-4, 0.5, 6e-3, 4.4e-3, N, nx=10, ny=10))
    fine = np.array(fastsim(4e-4, 6e-4, 0.5, 6e-3, 4.4e-3, N, nx=80, ny=80))
    default = np.array(fastsim(4e-4, 6e-4, 0.5, 6e-3, 4.4e-3, N))
    assert np.abs(default - fine)[:2].max() < 0.01 * MU * N
    assert np.abs(coarse - fine)[:2].max() < 0.03 * MU * N


def test_kernel_is_the_wrapper_without_checks():
    c11, c22, c23 = kalker_coefficients(6 / 4.4, NU)
    assert fastsim_kernel(1e-3, -2e-3, 0.3, 6e-3, 4.4e-3, N, MU, G, c11, c22, c23, 20, 20,
                          True) == fastsim(1e-3, -2e-3, 0.3, 6e-3, 4.4e-3, N, MU, G, NU)


# -- partial slip: the simplified theory's strip solution ----------------------------------------

CIRCLE_C11, CIRCLE_C22 = 4.12, 3.67
"""Kalker (1990) Table E3 at a/b = 1, nu = 0.25, typed in: a reference that no change of the
model's coefficients or flexibilities moves."""

PARTIAL_SLIP_CREEPAGES = (3e-4, 6e-4, 1e-3, 2e-3)
"""Pure longitudinal or lateral creepages on the circle below: 0.14-0.75 mu N, partial slip."""


def strip_theory_force(creepage: float, a: float, b: float, normal_force: float, mu: float,
                       coefficient: float, shear_modulus: float, n_strips: int = 20000) -> float:
    """The force [N] (magnitude, opposing the creepage) of Kalker's simplified theory for a
    pure longitudinal (or, with C22, lateral) creepage on an ellipse with the parabolic
    traction bound, in closed form per strip and summed over ``n_strips`` strips.

    On the strip of half-length h (at lateral y) the traction grows from the leading edge
    x = h as p = k (h - x), k = creepage / L, L = 8 a / (3 C G); the bound is
    mu p0 (h^2 - x^2) / a^2 with p0 = 2 N / (pi a b). They meet where h + x = s = k a^2 / (mu p0)
    (the same on every strip): adhesion over the length u = 2h - s ahead of it (u = 0 where
    s >= 2h, full slip), sliding on the bound behind it. The strip carries
    k u^2 / 2 + mu p0 / a^2 (h^2 (x* + h) - (x*^3 + h^3) / 3), x* = h - u.
    """
    p0 = 2.0 * normal_force / (math.pi * a * b)
    k = creepage * 3.0 * coefficient * shear_modulus / (8.0 * a)
    s = k * a * a / (mu * p0)
    y = -b + (np.arange(n_strips) + 0.5) * 2.0 * b / n_strips
    h = a * np.sqrt(1.0 - (y / b) ** 2)
    u = np.where(s < 2.0 * h, 2.0 * h - s, 0.0)
    xs = h - u
    strip = 0.5 * k * u * u + mu * p0 / (a * a) * (h * h * (xs + h) - (xs ** 3 + h ** 3) / 3.0)
    return float(strip.sum() * 2.0 * b / n_strips)


def strip_theory_errors(stiffness_scale: float = 1.0, n: int = 20) -> float:
    """The largest relative difference between FASTSIM (``n`` x ``n``, creep stiffness scaled
    by ``stiffness_scale``: 1 is the model) and the strip solution, over
    :data:`PARTIAL_SLIP_CREEPAGES`, longitudinal and lateral, on a 5 mm circle at 50 kN."""
    a = b = 5e-3
    worst = 0.0
    for axis, coefficient in ((0, CIRCLE_C11), (1, CIRCLE_C22)):
        for creepage in PARTIAL_SLIP_CREEPAGES:
            creep = [0.0, 0.0, 0.0]
            creep[axis] = creepage
            force = -fastsim(*creep, a, b, N, MU, G * stiffness_scale, 0.25, nx=n, ny=n)[axis]
            exact = strip_theory_force(creepage, a, b, N, MU, coefficient, G)
            worst = max(worst, abs(force / exact - 1.0))
    return worst


def test_partial_slip_is_the_simplified_theorys_strip_solution():
    # measured 0.26 % on the default 20 x 20 grid, 0.04 % on 80 x 80 (second order)
    assert strip_theory_errors() < 5e-3
    assert strip_theory_errors(n=80) < 1e-3


@pytest.mark.parametrize("stiffness_scale", [0.9, 0.99, 1.01, 1.1])
def test_a_creep_stiffness_off_by_one_percent_fails_the_strip_check(stiffness_scale):
    # the check's sensitivity, proven: FASTSIM with its flexibilities scaled (measured 0.5-1.2 %
    # off at 1 %, 5.5-9.7 % at 10 %) fails the 0.5 % of the test above
    assert strip_theory_errors(stiffness_scale) > 5e-3


@pytest.mark.parametrize("g, c_ref", [
    # Kalker (1990) Table E3 at its nodes, nu = 0.25
    (1.0, (4.12, 3.67, 1.47)),
    (0.5, (3.62, 3.01, 0.929)),
    (0.1, (3.31, 2.52, 0.473)),
    (2.0, (5.10, 4.90, 2.62)),
    (10.0, (11.7, 12.8, 14.6)),
])
def test_kalker_table_at_its_nodes(g, c_ref):
    assert kalker_coefficients(g, 0.25) == pytest.approx(c_ref, abs=1e-12)


def test_kalker_coefficients_continuous_and_poisson_exact_at_columns():
    for nu in KALKER_POISSON:
        assert kalker_coefficients(1.0 - 1e-12, nu) == pytest.approx(
            kalker_coefficients(1.0 + 1e-12, nu), rel=1e-9)
        for g in (0.1, 10.0):  # table edge to Kalker's asymptote
            inside = kalker_coefficients(g, nu)
            beyond = kalker_coefficients(g * (1 + 1e-9) if g > 1 else g * (1 - 1e-9), nu)
            assert beyond == pytest.approx(inside, rel=1e-6)
    # a long flange patch (a/b = 20): C11 grows like (b/a)^-1 / log, C23 like (b/a)^-1.5
    c10, c20 = kalker_coefficients(10.0, NU), kalker_coefficients(20.0, NU)
    assert 1.5 < c20[0] / c10[0] < 2.0
    assert 2.3 < c20[2] / c10[2] < 2.9


def test_kalker_coefficients_of_the_reference_note():
    # reference/manchester-coach.md: C11 = 4.55, C22 = 4.14, C23 = 1.86 for 5.9 x 4.4 mm
    assert kalker_coefficients(5.9 / 4.4, NU) == pytest.approx((4.55, 4.14, 1.86), abs=0.03)


@pytest.mark.parametrize("kwargs, name", [
    ({"xi": math.nan}, "xi"),
    ({"a_m": 0.0}, "a_m"),
    ({"b_m": -1.0}, "b_m"),
    ({"normal_force_N": -1.0}, "normal_force_N"),
    ({"friction_coefficient": -0.1}, "friction_coefficient"),
    ({"nx": 1}, "nx"),
])
def test_invalid_inputs_name_the_parameter(kwargs, name):
    args = {"xi": 0.0, "eta": 0.0, "phi": 0.0, "a_m": 6e-3, "b_m": 4e-3, "normal_force_N": N}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        fastsim(**args)
    with pytest.raises(ValueError, match="a_over_b"):
        kalker_coefficients(0.0, NU)
