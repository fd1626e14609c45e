"""Composite Gauss-Legendre quadrature on an interval.

With G nodes per panel the rule is exact for polynomials of degree 2G - 1 on
each panel; for a smooth integrand the error of the composite rule on M
panels of width h = T/M is bounded by
    T * h^(2G) * (G!)^4 / ((2G + 1) ((2G)!)^3) * max |f^(2G)|,
which for G = 8 and the trajectories we integrate (a few seconds, frequencies
of a few rad/s) is far below double-precision rounding once h < 0.1 s.
"""
from __future__ import annotations

import numpy as np


def gauss_legendre(t0: float, t1: float, nodes: int, per_panel: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (N,) and weights (N,) of a composite rule with about `nodes` points on [t0, t1]."""
    if not t1 > t0:
        raise ValueError(f"gauss_legendre: need t1 > t0, got [{t0}, {t1}]")
    panels = max(1, int(np.ceil(nodes / per_panel)))
    x, w = np.polynomial.legendre.leggauss(per_panel)
    edges = np.linspace(t0, t1, panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    t = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return t, weights
