"""The paper's trajectory-specific simplification (Eqs. 2-9)."""
import numpy as np
import pytest

import generator
from generator.quadrature import gauss_legendre
from generator.simplify import gram_schmidt, simplify


class Sines:
    """A smooth analytic trajectory: every joint swings about mid-range at its own frequency."""

    def __init__(self, robot, tf=4.0):
        self.n, self.tf = robot.n, tf
        lim = robot.position_limits
        self.c = lim.mean(axis=1)
        self.A = 0.3 * (lim[:, 1] - lim[:, 0]) / 2
        self.w = np.linspace(0.9, 2.1, robot.n)

    def sample(self, t):
        t = np.asarray(t, dtype=float)[..., None]
        s, c = np.sin(self.w * t), np.cos(self.w * t)
        return self.c + self.A * s, self.A * self.w * c, -self.A * self.w**2 * s


def test_two_functions_by_hand():
    """phi = (1, t) on [0, 1], alpha = 2 + 3t, omega = 1.

    Eq. 3: Q_1 = <alpha,1>^2/<1,1> = 3.5^2 = 12.25, Q_2 = <alpha,t>^2/<t,t> = 2^2/(1/3) = 12,
    so phi_1 is selected first with k = 3.5 (Eq. 4). Eqs. 6-7: phi_2^(2) = t - 1/2,
    alpha^(2) = 3t - 1.5, k = <alpha^(2), phi_2^(2)>/<phi_2^(2)^2> = (1/4)/(1/12) = 3, and
    Eq. 8 gives back 3.5 + 3 (t - 1/2) = 2 + 3t in the original basis.
    """
    t, w = gauss_legendre(0.0, 1.0, 16)  # exact for these polynomials
    phi = np.stack([np.ones_like(t), t], axis=1)
    alpha = (2 + 3 * t)[:, None]
    sel, S = gram_schmidt(phi, alpha, np.array([1.0]), w, 1)
    assert sel == [0] and np.allclose(S, [[3.5, 0.0]], atol=1e-14)
    sel, S = gram_schmidt(phi, alpha, np.array([1.0]), w, 2)
    assert sel == [0, 1] and np.allclose(S, [[2.0, 3.0]], atol=1e-13)


def test_ties_go_to_the_lowest_index():
    t, w = gauss_legendre(0.0, 2 * np.pi, 64)
    phi = np.stack([np.sin(t), np.cos(t)], axis=1)  # equal norms and equal projections
    sel, _ = gram_schmidt(phi, (np.sin(t) + np.cos(t))[:, None], np.array([1.0]), w, 1)
    assert sel == [0]
    sel, _ = gram_schmidt(phi[:, ::-1], (np.sin(t) + np.cos(t))[:, None], np.array([1.0]), w, 1)
    assert sel == [0]


@pytest.fixture(scope="module", params=generator.shipped_robots())
def case(request):
    m = generator.exact_model(request.param)
    return m, Sines(m.robot)


def test_zeta_p_reproduces_the_exact_model(case):
    m, traj = case
    s = simplify(m, m.p, traj)
    assert s.bounds["alpha"].max() < 1e-12
    q, qd, _ = traj.sample(np.linspace(0, traj.tf, 50))
    assert np.abs(s.D(q) - m.D(q)).max() < 1e-12
    assert np.abs(s.C(q, qd) - m.C(q, qd)).max() < 1e-11
    assert np.abs(s.G(q) - m.G(q)).max() < 1e-11


def test_selection_is_stable_in_the_quadrature_and_deterministic(case):
    m, traj = case
    for zeta in sorted({1, 2, 3, max(1, m.p // 4), max(1, m.p // 2)}):
        a = simplify(m, zeta, traj, nodes=1000).selected
        assert a == simplify(m, zeta, traj, nodes=10000).selected
        assert a == simplify(m, zeta, traj, nodes=1000).selected


def test_bounds_hold_at_fresh_points(case):
    """The error at 1e5 fresh random points of the trajectory never exceeds delta alpha_max (Eq. 9)."""
    m, traj = case
    t = np.random.default_rng(20).uniform(0, traj.tf, 100_000)
    q, _, _ = traj.sample(t)
    exact = m.alpha(q)
    for zeta in sorted({1, 2, max(1, m.p // 8)}):
        s = simplify(m, zeta, traj)
        err = np.abs(s.alpha(q) - exact).max(axis=0)
        # the bound is a maximum over the same functions: rounding (1e-12 relative) only
        assert np.all(err <= s.bounds["alpha"] * (1 + 1e-9) + 1e-12)
        exact_rows = [r for r in range(len(m.coefficients)) if r not in s.simplified]
        assert np.all(s.bounds["alpha"][exact_rows] == 0)


def test_simplified_model_evaluates_only_what_it_needs(case):
    m, traj = case
    zeta = min(3, m.p)
    s = simplify(m, zeta, traj)
    assert len(s.selected) <= zeta
    for r in s.simplified:
        assert set(np.flatnonzero(s.K[r])) <= set(s.selected)


def test_zeta_out_of_range_is_an_error():
    m = generator.exact_model("planar2")
    with pytest.raises(ValueError, match=r"expected an integer in 1\.\.5"):
        simplify(m, 0, Sines(m.robot))
    with pytest.raises(ValueError, match=r"1\.\.5"):
        simplify(m, 6, Sines(m.robot))
