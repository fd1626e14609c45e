"""Proved remainders for the maximum searches: how far an error coefficient can rise between points.

A search (`generator.search`) evaluates e(q) = sum_l c_l phi_l(q) at points; what
makes its maximum a bound is a remainder that covers the rest of the domain. Over
a cell {x_c + v : |v_d| <= w_d} of a smooth parametrisation q(x), Taylor's theorem
with the exact value and gradient at the centre gives

    |e(x_c + v)| <= |e(x_c)| + sum_d |de/dx_d(x_c)| w_d + 1/2 sup |d^2/ds^2 e(q(x_c + s v))|,

and the last term is bounded from the basis itself: for phi = M(q) T(k.q) (a
monomial of the prismatic coordinates times a cosine or a sine),

    |d^T grad phi| <= gb . |d|,    |d^T Hess phi d| <= |d|^T Hb |d|

over |q_j| <= Q_j, with gb = grad-bound of M + Mbar |k| and
Hb = Hess-bound of M + |k| gradM^T + gradM |k|^T + Mbar |k||k|^T. Summed with |c_l| these
give one vector g (n,) and one matrix H (n, n) per coefficient, so the remainder of
a cell costs n^2 operations whatever the basis size.

Rounding: a function is evaluated with an error below (|k|_1 Q + n + 2) u (the
phase k.q carries |k|_1 Q n u, the sine or cosine one more u), and a sum of p
products adds p u of sum |c_l| |phi_l|; `rounding` bounds both.
"""
from __future__ import annotations

import numpy as np

U = np.finfo(float).eps / 2  # unit roundoff


class Jets:
    """Per basis function l: gb (p, n) and Hb (p, n, n), the bounds above, over |q_j| <= Q_j (n,).

    freq (p, n) integer frequencies, powers (p, n) integer exponents (prismatic joints).
    """

    def __init__(self, freq: np.ndarray, powers: np.ndarray, Q: np.ndarray) -> None:
        k = np.abs(np.asarray(freq, dtype=float))
        a = np.asarray(powers, dtype=int)
        Q = np.asarray(Q, dtype=float)
        p, n = k.shape
        self.n, self.p = n, p
        self.phase = k @ Q  # (p,) the largest |k . q|
        # the monomial's bounds: Mbar = prod Q^a, its first and second partial derivatives'
        fac = Q[None, :] ** a  # (p, n)
        dfac = np.where(a > 0, a * Q[None, :] ** np.maximum(a - 1, 0), 0.0)
        d2fac = np.where(a > 1, a * (a - 1) * Q[None, :] ** np.maximum(a - 2, 0), 0.0)
        Mbar = np.prod(fac, axis=1)
        dM = np.zeros((p, n))
        d2M = np.zeros((p, n, n))
        for j in np.flatnonzero(a.any(axis=0)):
            others = np.prod(np.delete(fac, j, axis=1), axis=1)
            dM[:, j] = dfac[:, j] * others
            d2M[:, j, j] = d2fac[:, j] * others
            for i in np.flatnonzero(a.any(axis=0)):
                if i > j:
                    rest = np.prod(np.delete(fac, [i, j], axis=1), axis=1)
                    d2M[:, i, j] = d2M[:, j, i] = dfac[:, i] * dfac[:, j] * rest
        self.gb = dM + Mbar[:, None] * k
        self.Hb = d2M + k[:, :, None] * dM[:, None, :] + dM[:, :, None] * k[:, None, :] + Mbar[:, None, None] * k[:, :, None] * k[:, None, :]
        self.Mbar = Mbar
        # third order for trigonometric bases: |d^3/ds^3 T(k . q)| <= (|k| . |dq/ds|)^3
        self.T3 = None if a.any() else (k[:, :, None, None] * k[:, None, :, None] * k[:, None, None, :]).reshape(p, -1)

    def of(self, dk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """g (R, n) and H (R, n, n) of the coefficients dk (R, p): sum_l |dk_l| gb_l and sum_l |dk_l| Hb_l."""
        c = np.abs(np.atleast_2d(dk))
        return c @ self.gb, (c @ self.Hb.reshape(self.p, -1)).reshape(-1, self.n, self.n)

    def cubic(self, dk: np.ndarray) -> np.ndarray | None:
        """T3 (R, n, n, n) = sum_l |dk_l| |k_l| x |k_l| x |k_l| for a trigonometric basis; None with monomials."""
        if self.T3 is None:
            return None
        c = np.abs(np.atleast_2d(dk))
        return (c @ self.T3).reshape(-1, self.n, self.n, self.n)

    def triangle(self, dk: np.ndarray) -> np.ndarray:
        """(R,) sum_l |dk_l| Mbar_l: the triangle inequality's bound of max |e| over the domain."""
        return np.abs(np.atleast_2d(dk)) @ self.Mbar * (1.0 + 4 * U * self.p)

    def rounding(self, dk: np.ndarray, reach: float = 0.0) -> np.ndarray:
        """(R,) a bound on the rounding error of e and of grad e . v (|v| within `reach` in |k| . |v|).

        Each of the p_R used functions is evaluated to (|k|_1 Q + n + 2) u of its bound Mbar,
        the sum of products adds p_R u of sum |c| Mbar; the factor 2 covers the gradient
        term, whose size is below sum |c| Mbar reach.
        """
        c = np.abs(np.atleast_2d(dk))
        used = np.count_nonzero(c, axis=1)
        per = (self.phase + self.n + 2.0) * self.Mbar
        return 2.0 * U * (1.0 + reach) * (c @ per + used * (c @ self.Mbar))
