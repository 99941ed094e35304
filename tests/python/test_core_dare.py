"""Steady-state gains: the core's Riccati solvers against scipy.linalg.solve_discrete_are."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import reference as ref

nat = pytest.importorskip("traction._native")

# Realistic ranges: 1 kHz .. 5 Hz, wheel poles from none to -400 1/s (a stiff
# geared motor), angle noise from a 20-bit absolute encoder to a coarse 64-count one,
# with and without extra speed noise.
DTS = [1e-3, 3e-3, 0.01, 0.05, 0.2]
POLES = [0.0, -40.0, -400.0]
ANGLE_NOISE = [1e-5, 4.4e-4, 2.8e-2]
SPEED_NOISE = [0.0, 0.1]

# scipy's generalised-eigenvalue solution itself is only good to ~1e-9 relative on
# the worst-conditioned cases of this grid (its Riccati residual is larger than the
# core's), so the comparison is at 1e-7 relative and the residual at 1e-12.
RTOL_2X2 = 1e-7
RTOL_SCALAR = 1e-9
RESIDUAL = 1e-12


def _grid():
    for dt, a, sth, sw in itertools.product(DTS, POLES, ANGLE_NOISE, SPEED_NOISE):
        model = ref.Model(1.0, -a, 1.0)
        yield dt, model, ref.speed_variance(sth, sw, dt)


def test_scalar_gain_matches_scipy():
    n = 0
    for dt, model, r in _grid():
        phi, _ = model.zoh(dt)
        for q in [1e-2, 1.0, 50.0, 1e4]:
            p = nat.dare_scalar(phi, q * dt, r)
            want = float(ref.dare_prior([[phi]], [1.0], [[q * dt]], r)[0, 0])
            assert p == pytest.approx(want, rel=RTOL_SCALAR), (dt, model, r, q)
            assert ref.riccati_residual([[p]], [[phi]], [1.0], [[q * dt]], r) < RESIDUAL
            n += 1
    assert n == len(DTS) * len(POLES) * len(ANGLE_NOISE) * len(SPEED_NOISE) * 4


@pytest.mark.parametrize(
    "phi,q,r",
    [(1.0, 0.0, 1.0), (0.5, 0.0, 1.0), (0.9, 1.0, 0.0), (1.5, 0.0, 1.0), (2.0, 0.3, 0.1)],
)
def test_scalar_edge_cases(phi, q, r):
    p = nat.dare_scalar(phi, q, r)
    if q == 0.0 and abs(phi) <= 1.0:
        assert p == 0.0  # nothing drives the state: the filter becomes certain
    elif r == 0.0:
        assert p == q  # a perfect measurement: prior = one step of process noise
    elif q == 0.0:
        # Unstable, undriven: the stabilising solution is r (phi^2 - 1).
        assert p == pytest.approx(r * (phi**2 - 1.0), rel=1e-12)
    else:
        want = float(ref.dare_prior([[phi]], [1.0], [[q]], r)[0, 0])
        assert p == pytest.approx(want, rel=RTOL_SCALAR)


@pytest.mark.parametrize("bad", [(np.nan, 1.0, 1.0), (0.9, -1.0, 1.0), (0.9, 1.0, -1.0)])
def test_scalar_refuses_bad_input(bad):
    assert nat.dare_scalar(*bad) is None


def test_augmented_gain_matches_scipy():
    h = np.array([1.0, 0.0])
    n = 0
    for dt, model, r in _grid():
        for qw, qd in itertools.product([0.0, 1.0], [1.0, 2e5, 1e8]):
            f, _, q = ref.augmented_matrices(model, qw, qd, dt)
            p = nat.dare_2x2(f, h, q, r)
            assert p is not None, (dt, model, r, qw, qd)
            p = np.array(p)
            want = ref.dare_prior(f, h, q, r)
            err = np.max(np.abs(p - want)) / np.max(np.abs(want))
            assert err < RTOL_2X2, (dt, model, r, qw, qd, err)
            assert ref.riccati_residual(p, f, h, q, r) < RESIDUAL
            np.testing.assert_array_equal(p, p.T)
            assert np.all(np.linalg.eigvalsh(p) > -1e-12 * np.max(np.abs(p)))
            n += 1
    assert n == 6 * len(DTS) * len(POLES) * len(ANGLE_NOISE) * len(SPEED_NOISE)


def test_general_2x2_matches_scipy():
    """Random (seeded) transitions incl. unstable and oscillatory ones, general h."""
    rng = np.random.default_rng(20240611)
    checked = 0
    for _ in range(200):
        f = rng.normal(scale=0.8, size=(2, 2))
        h = rng.normal(size=2)
        m = rng.normal(size=(2, 2))
        q = m @ m.T + 1e-3 * np.eye(2)
        r = float(10 ** rng.uniform(-3, 1))
        try:
            want = ref.dare_prior(f, h, q, r)
        except (ValueError, np.linalg.LinAlgError):
            continue
        p = nat.dare_2x2(f, h, q, r)
        assert p is not None, (f, h, q, r)
        p = np.array(p)
        err = np.max(np.abs(p - want)) / np.max(np.abs(want))
        assert err < RTOL_2X2, (f, h, q, r, err)
        checked += 1
    assert checked > 150


def test_2x2_decoupled_equals_scalar():
    f = np.diag([0.8, 0.5])
    q = np.diag([0.1, 0.2])
    p = np.array(nat.dare_2x2(f, np.array([1.0, 0.0]), q, 0.3))
    assert p[0, 0] == pytest.approx(nat.dare_scalar(0.8, 0.1, 0.3), rel=1e-10)
    # The unmeasured stable mode keeps its open-loop (Lyapunov) variance.
    assert p[1, 1] == pytest.approx(0.2 / (1 - 0.25), rel=1e-10)
    assert abs(p[0, 1]) < 1e-12


def test_2x2_unobservable_unstable_mode_has_no_solution():
    f = np.diag([0.5, 1.2])  # the second mode is unstable and not measured
    assert nat.dare_2x2(f, np.array([1.0, 0.0]), np.eye(2), 0.1) is None
    assert nat.dare_2x2(np.eye(2), np.array([1.0, 0.0]), np.eye(2), 0.0) is None


def test_2x2_rejects_bad_shapes():
    with pytest.raises(ValueError, match="2"):
        nat.dare_2x2(np.eye(3), np.array([1.0, 0.0]), np.eye(2), 1.0)
