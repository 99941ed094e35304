"""Magic Formula (thesis eq. 1) against the published formula evaluated in NumPy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference as ref
import scipy.optimize

nat = pytest.importorskip("traction._native")

# (B, C, D, E): the two surface presets, a peaky dry-road-like curve, negative and
# positive curvature, C <= 1 (no peak) and the extremes of the allowed ranges.
COEFFS = [
    (6.0, 1.3, 0.58, 0.0),  # carpet preset
    (4.0, 1.4, 0.22, 0.0),  # sand preset
    (10.0, 1.9, 1.0, 0.97),
    (4.0, 1.4, 0.35, -0.5),
    (12.0, 1.65, 0.9, -2.0),
    (0.5, 1.1, 2.5, 0.5),
    (6.0, 0.8, 0.5, 0.0),
    (100.0, 1.999, 3.0, -10.0),
]
SLIPS = np.concatenate([np.linspace(-1.5, 1.5, 3001), [-50.0, -1e-9, 0.0, 1e-9, 50.0]])


@pytest.mark.parametrize("b,c,d,e", COEFFS)
def test_mu_matches_published_formula(b, c, d, e):
    got = nat.magic_formula(b, c, d, e, SLIPS)
    want = ref.mf_mu(b, c, d, e, SLIPS)
    # Same formula in float64 through different libm's: a few ulp of D.
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14 * d)
    # Odd in the slip, zero at zero slip.
    np.testing.assert_allclose(nat.magic_formula(b, c, d, e, -SLIPS), -got, rtol=0, atol=1e-15 * d)
    assert nat.magic_formula(b, c, d, e, np.array([0.0]))[0] == 0.0


@pytest.mark.parametrize("b,c,d,e", COEFFS)
def test_slope_matches_analytic_derivative(b, c, d, e):
    got = nat.magic_formula_slope(b, c, d, e, SLIPS)
    want = ref.mf_slope(b, c, d, e, SLIPS)
    scale = d * b * c * (1.0 + abs(e))
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13 * scale)
    # Keep the oracle honest: the NumPy derivative equals a central difference.
    k = np.linspace(-1.5, 1.5, 301)
    h = 1e-6
    num = (ref.mf_mu(b, c, d, e, k + h) - ref.mf_mu(b, c, d, e, k - h)) / (2 * h)
    np.testing.assert_allclose(ref.mf_slope(b, c, d, e, k), num, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("b,c", [(6.0, 1.3), (4.0, 1.4), (10.0, 1.9), (1.0, 1.05), (50.0, 1.6)])
def test_peak_closed_form_when_e_is_zero(b, c):
    d = 0.7
    k_peak, mu_peak = nat.magic_formula_peak(b, c, d, 0.0)
    assert k_peak == pytest.approx(ref.mf_peak_closed_form(b, c), rel=1e-10)
    assert mu_peak == pytest.approx(d, rel=1e-12)
    # The slope changes sign at the peak (regions D and G).
    s = nat.magic_formula_slope(b, c, d, 0.0, np.array([0.99 * k_peak, 1.01 * k_peak]))
    assert s[0] > 0 > s[1]


@pytest.mark.parametrize(
    "b,c,d,e",
    [(4.0, 1.4, 0.35, -0.5), (12.0, 1.65, 0.9, -2.0), (10.0, 1.9, 1.0, 0.97), (6.0, 1.3, 0.6, 0.5)],
)
def test_peak_matches_numerical_maximum_when_e_nonzero(b, c, d, e):
    k_peak, mu_peak = nat.magic_formula_peak(b, c, d, e)
    # Bracket the first zero of the slope on a grid, then refine with Brent.
    k = np.geomspace(1e-6, 1e3, 20001)
    s = ref.mf_slope(b, c, d, e, k)
    i = int(np.argmax(s < 0))
    assert i > 0, "the reference found no peak"
    k_ref = scipy.optimize.brentq(lambda x: ref.mf_slope(b, c, d, e, x), k[i - 1], k[i], xtol=1e-15)
    assert k_peak == pytest.approx(k_ref, rel=1e-8)
    assert mu_peak == pytest.approx(float(ref.mf_mu(b, c, d, e, k_ref)), rel=1e-12)
    assert mu_peak == pytest.approx(d, rel=1e-12)


@pytest.mark.parametrize("c", [0.5, 0.9, 1.0])
def test_no_peak_when_c_at_most_one(c):
    k_peak, mu_peak = nat.magic_formula_peak(6.0, c, 0.5, 0.0)
    assert math.isinf(k_peak) and k_peak > 0
    assert np.all(ref.mf_slope(6.0, c, 0.5, 0.0, np.linspace(0, 100, 1001)) > 0)
    assert mu_peak == pytest.approx(float(ref.mf_mu(6.0, c, 0.5, 0.0, 1.0)), rel=1e-12)


def test_no_peak_when_e_is_one_and_c_small():
    """E = 1: phi = atan(B k) < pi/2, so for atan(pi/2) C < pi/2 (C < 1.565) mu rises for
    ever. Documented: kappa_peak = inf and mu_peak = mu(1) (as for C <= 1)."""
    b, c, d = 6.0, 1.3, 0.58
    k = np.geomspace(1e-6, 1e6, 2001)
    assert np.all(ref.mf_slope(b, c, d, 1.0, k) > 0)  # the oracle agrees: no peak
    k_peak, mu_peak = nat.magic_formula_peak(b, c, d, 1.0)
    assert math.isinf(k_peak) and k_peak > 0
    assert mu_peak == pytest.approx(float(ref.mf_mu(b, c, d, 1.0, 1.0)), rel=1e-12)


def test_peak_exists_when_e_is_one_and_c_large():
    b, c, d = 6.0, 1.9, 0.8  # atan(pi/2) C > pi/2: phi reaches tan(pi/2C)
    k_peak, mu_peak = nat.magic_formula_peak(b, c, d, 1.0)
    assert k_peak == pytest.approx(math.tan(math.tan(math.pi / (2 * c))) / b, rel=1e-9)
    assert mu_peak == pytest.approx(d, rel=1e-12)


@pytest.mark.parametrize(
    "args,field",
    [
        ((0.0, 1.3, 0.5, 0.0), "magic_formula.b"),
        ((6.0, 2.5, 0.5, 0.0), "magic_formula.c"),
        ((6.0, 1.3, 3.5, 0.0), "magic_formula.d"),
        ((6.0, 1.3, 0.5, 1.5), "magic_formula.e"),
        ((math.nan, 1.3, 0.5, 0.0), "magic_formula.b"),
    ],
)
def test_bad_coefficients_name_the_field(args, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        nat.magic_formula(*args, np.array([0.1]))
