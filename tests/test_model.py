"""Properties of the exact model, and agreement with independent implementations."""
import dataclasses

import numpy as np
import pytest
from conftest import PRISMATIC_ROBOT, ROOT, random_states

import generator
from firmware_sim import rk4_step
from generator import basis
from generator.robot import Body


def model_coefficients(m, q):
    """The coefficients of a taken straight from the CasADi model, (N, r)."""
    D, h, G = m.D(q), m.h(q), m.G(q)
    cols = []
    for kind, idx in m.indices:
        cols.append(D[:, idx[0], idx[1]] if kind == "d" else h[:, idx[0], idx[1], idx[2]] if kind == "h" else G[:, idx[0]])
    return np.stack(cols, axis=1)


def test_basis_reconstruction_is_exact(model):
    # 1000 random states anywhere (not only inside the limits): the expansion is exact, not a fit.
    rng = np.random.default_rng(1)
    q = rng.uniform(-np.pi, np.pi, (1000, model.n)) * 2
    exact = model_coefficients(model, q)
    approx = model.alpha(q)
    # The decomposition zeroes coefficients below ROUNDING (1e-11) of their family's largest as noise; on the
    # imported UR5 (whose URDF writes pi/2 as 1.570796325, leaving genuine cos = 1.8e-9 cross terms) what it
    # drops adds up to ~5e-12 of the scale, so 2 ROUNDING bounds it (the PUMA's error is ~1e-15)
    from generator.basis import ROUNDING

    scale = np.maximum(1.0, np.abs(exact).max(axis=0))
    assert np.abs(approx - exact).max(axis=0).max() < 2 * ROUNDING * scale.max()
    assert (np.abs(approx - exact) / scale).max() < 2 * ROUNDING


def test_every_model_entry_is_covered(model):
    """Coefficients left out of a (duplicates, zeros) are really duplicates or zeros."""
    n = model.n
    rng = np.random.default_rng(2)
    q = rng.uniform(-3, 3, (50, n))
    D, h, G = model.D(q), model.h(q), model.G(q)
    have = {(kind, idx) for kind, idx in model.indices}
    for i in range(n):
        assert np.allclose(D[:, i, :], D[:, :, i], atol=1e-12)
        assert (("g", (i,)) in have) or np.abs(G[:, i]).max() < 1e-12
        for j in range(n):
            a, b = min(i, j), max(i, j)
            assert (("d", (a, b)) in have) or np.abs(D[:, i, j]).max() < 1e-12
            for k in range(n):
                assert np.allclose(h[:, i, j, k], h[:, i, k, j], atol=1e-12)
                jj, kk = min(j, k), max(j, k)
                assert (("h", (i, jj, kk)) in have) or np.abs(h[:, i, j, k]).max() < 1e-12
    assert len(set(model.coefficients)) == len(model.coefficients)
    assert model.K.shape == (len(model.coefficients), model.p)
    assert all(np.count_nonzero(row) > 0 for row in model.K)
    assert all(np.count_nonzero(col) > 0 for col in model.K.T)


def test_basis_is_linearly_independent(model):
    rng = np.random.default_rng(3)
    phi = model.phi(rng.uniform(-np.pi, np.pi, (4 * model.p, model.n)))
    assert np.linalg.matrix_rank(phi) == model.p


def test_K_last_is_the_last_links_part(model):
    # An independent build of the same arm with the last link (and payload) 1.7 times heavier.
    r = model.robot
    links = r.links[:-1] + (Body(r.links[-1].pseudo * 1.7),)
    payload = None if r.payload is None else Body(r.payload.pseudo * 1.7)
    heavy = generator.exact_model(dataclasses.replace(r, links=links, payload=payload), use_cache=False)
    K = model.K + 0.7 * model.K_last
    on = [model.basis.index(b) for b in heavy.basis]
    rows = [model.coefficients.index(c) for c in heavy.coefficients]
    assert np.allclose(K[np.ix_(rows, on)], heavy.K, rtol=0, atol=2 * basis.ROUNDING * np.abs(heavy.K).max())
    rest = np.ones(K.shape, bool)
    rest[np.ix_(rows, on)] = False
    assert np.abs(K[rest]).max(initial=0) <= 2 * basis.ROUNDING * np.abs(heavy.K).max()


def test_D_symmetric_positive_definite(model):
    q, _, _ = random_states(model.robot, 500, 4)
    D = model.D(q)
    assert np.abs(D - D.transpose(0, 2, 1)).max() < 1e-12
    assert np.linalg.eigvalsh(D).min() > 0


def test_Ddot_minus_2C_is_skew(model):
    q, qd, _ = random_states(model.robot, 200, 5)
    eps = 1e-6
    # Ddot along the motion by a central difference: error O(eps^2 |D'''|) ~ 1e-11
    Ddot = (model.D(q + eps * qd) - model.D(q - eps * qd)) / (2 * eps)
    N = Ddot - 2 * model.C(q, qd)
    scale = np.abs(Ddot).max() + np.abs(model.C(q, qd)).max()
    assert np.abs(N + N.transpose(0, 2, 1)).max() < 1e-7 * scale


def test_tau_agrees_with_pinocchio(model):
    pytest.importorskip("pinocchio")
    from pinocchio_ref import assert_matches_pinocchio

    q, qd, qdd = random_states(model.robot, 200, 6)
    assert_matches_pinocchio(model, zip(q, qd, qdd))


@pytest.mark.parametrize("name,links", [("puma560", 6), ("puma560_3", 3)])
def test_puma_agrees_with_robotics_toolbox(name, links):
    """The shipped PUMA files reproduce the toolbox's Puma560 (Corke & Armstrong-Helouvry 1994).

    Coulomb friction is off on both sides; armature J_m G^2 and viscous B_m G^2 are on.
    """
    rtb = pytest.importorskip("roboticstoolbox")
    ref = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=False)
    if links < 6:
        ref = rtb.DHRobot(ref.links[:links])
    from conftest import dynamics_rounding, term_scale

    m = generator.exact_model(name)
    q, qd, qdd = random_states(m.robot, 100, 7)
    tol = dynamics_rounding(m)  # rne is a Newton-Euler recursion too
    for s in zip(q, qd, qdd):
        expected = ref.rne(*s)
        assert np.abs(m.tau(*s) - expected).max() <= tol * term_scale(m, *s)


def test_regressor_times_theta_is_tau(model):
    q, qd, qdd = random_states(model.robot, 100, 8)
    Y = model.Y(q, qd, qdd)
    assert Y.shape == (100, model.n, len(model.theta))
    tau = model.tau(q, qd, qdd)
    # first order, each operation of the two CasADi functions and of the product rounds by u = 2^-53 of at most
    # the magnitude the products add up (measured: at most 3.1 u of it; the former limit, 1e-10 of |tau|, ~1e6 u)
    ops = model._f["Y"].n_instructions() + model._f["tau"].n_instructions() + 2 * len(model.theta)
    scale = np.abs(Y * model.theta).sum(axis=2).max()
    assert np.abs(Y @ model.theta - tau).max() <= ops * 2.0**-53 * scale
    # 10 inertial parameters per link, an armature and a viscous b_ii per joint, nonzero b_ij
    assert len(model.theta_names) == len(model.theta) == 12 * model.n + np.count_nonzero(np.triu(model.B, 1))


def test_power_balance(model):
    """d/dt (kinetic + potential) = qd^T (tau - B qd) along a simulated motion.

    The work integral rides along in the RK4 state, so both sides carry only the
    integrator's error (h = 1 ms, ~1e-10 relative).
    """
    r = model.robot
    n = r.n
    mid = r.position_limits.mean(axis=1)
    rng = np.random.default_rng(9)
    amp = 0.5 * np.abs(model.G(mid)).max() + 1.0
    w = rng.uniform(1, 3, n)

    def tau(t):
        return amp * np.sin(w * t) + model.G(mid)

    def f(s):
        t, x = s[0], s[1:]
        q, qd = x[:n], x[n : 2 * n]
        u = tau(t)
        qdd = model.forward_dynamics(q, qd, u)
        return np.concatenate([[1.0], qd, qdd, [qd @ (u - model.B @ qd)]])

    s = np.concatenate([[0.0], mid, 0.3 * r.velocity_limits, [0.0]])
    energy0 = model.kinetic_energy(s[1 : n + 1], s[n + 1 : 2 * n + 1]) + model.potential_energy(s[1 : n + 1])
    for _ in range(500):
        s = rk4_step(f, s, 1e-3)
    q, qd, work = s[1 : n + 1], s[n + 1 : 2 * n + 1], s[-1]
    energy1 = model.kinetic_energy(q, qd) + model.potential_energy(q)
    assert abs((energy1 - energy0) - work) < 1e-7 * (abs(energy0) + abs(energy1) + abs(work))
    assert abs(work) > 1e-3  # the motion did exchange energy


def test_batch_and_single_agree(model):
    q, qd, qdd = random_states(model.robot, 3, 10)
    assert np.allclose(model.tau(q, qd, qdd)[1], model.tau(q[1], qd[1], qdd[1]), rtol=0, atol=1e-12)
    assert np.allclose(model.D(q)[2], model.D(q[2]), rtol=0, atol=1e-14)
    assert model.phi(q).shape == (3, model.p) and model.phi(q[0]).shape == (model.p,)


def test_sizes_checked_at_the_boundary():
    m = generator.exact_model("planar2")
    with pytest.raises(ValueError, match=r"expected \(2,\)"):
        m.D(np.zeros(3))
    with pytest.raises(ValueError, match="like the others"):
        m.tau(np.zeros((4, 2)), np.zeros((3, 2)), np.zeros((4, 2)))


def test_planar2_by_hand():
    """The two-link arm's coefficients, derived by hand in planar2.toml's header."""
    m = generator.exact_model("planar2")
    q = np.random.default_rng(11).uniform(-3, 3, (20, 2))
    a = dict(zip(m.coefficients, m.alpha(q).T))
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    g = 9.81
    expected = {
        "d11": 5 / 3 + c2,
        "d12": 1 / 3 + c2 / 2,
        "d22": np.full(20, 1 / 3),
        "h112": -s2 / 2,
        "h122": -s2 / 2,
        "h211": s2 / 2,
        "g1": g * (1.5 * np.cos(q[:, 0]) + 0.5 * np.cos(q[:, 0] + q[:, 1])),
        "g2": g * 0.5 * np.cos(q[:, 0] + q[:, 1]),
    }
    assert set(a) == set(expected)
    for name, v in expected.items():
        assert np.allclose(a[name], v, rtol=0, atol=1e-12), name


def test_bartoszewicz3_structure_matches_the_notes():
    """NOTES.md: d11 has five terms, d22 and d23 two, d33 one, g2 two and g3 one."""
    m = generator.exact_model("bartoszewicz3")
    counts = m.term_counts
    assert (counts["d11"], counts["d22"], counts["d23"], counts["d33"], counts["g2"], counts["g3"]) == (5, 2, 2, 1, 2, 1)
    d11 = {m.basis[l] for l in np.flatnonzero(m.K[m.coefficients.index("d11")])}
    assert d11 == {"1", "cos(2*q2)", "cos(2*q2 + q3)", "cos(2*q2 + 2*q3)", "cos(q3)"}
    assert {m.basis[l] for l in np.flatnonzero(m.K[m.coefficients.index("g2")])} == {"cos(q2)", "cos(q2 + q3)"}
    assert "g1" not in m.coefficients  # joint 1 is vertical: no gravity torque


def test_prismatic_joint_exact(tmp_path):
    """A prismatic joint enters as monomials; the expansion is still exact."""

    p = tmp_path / "rp.toml"
    p.write_text(PRISMATIC_ROBOT)
    m = generator.exact_model(str(p), use_cache=False)
    assert any("q2" in b and "cos" not in b and "sin" not in b for b in m.basis)
    q = np.random.default_rng(12).uniform(-1, 1, (300, 3))
    exact = model_coefficients(m, q)
    assert np.abs(m.alpha(q) - exact).max() < 1e-12 * max(1.0, np.abs(exact).max())
    pytest.importorskip("pinocchio")
    from pinocchio_ref import assert_matches_pinocchio

    assert_matches_pinocchio(m, zip(q, q[::-1], q[:, ::-1]))


def test_payload_is_lumped_into_the_last_link(tmp_path):
    """A payload gives the same model as the last link with the payload's inertia added by hand,
    and agrees with Pinocchio."""
    base = (generator.robot.resources.files("generator.robots") / "planar2.toml").read_text()
    with_payload = base + '\n[payload]\nmass = 0.7\ncom = [0.9, 0.1, 0.0]\ninertia = [0.001, 0.002, 0.003, 0.0, 0.0, 0.0]\n'
    p = tmp_path / "payload.toml"
    p.write_text(with_payload)
    m = generator.exact_model(str(p), use_cache=False)
    plain = generator.exact_model("planar2")
    # by hand: point mass 0.7 at (0.9, 0.1) in link 2's frame, plus its own Izz = 0.003
    q = np.random.default_rng(13).uniform(-3, 3, (20, 2))
    l1 = np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], 1)
    ang = q[:, 0] + q[:, 1]
    rot = np.stack([np.stack([np.cos(ang), -np.sin(ang)], 1), np.stack([np.sin(ang), np.cos(ang)], 1)], 1)
    pos = l1 + np.einsum("nij,j->ni", rot, [0.9, 0.1])
    # gravity torque of the payload: -d/dq (m g y)
    dy_dq1 = pos[:, 0]
    dy_dq2 = pos[:, 0] - l1[:, 0]
    extra_g = 0.7 * 9.81 * np.stack([dy_dq1, dy_dq2], 1)
    assert np.allclose(m.G(q) - plain.G(q), extra_g, rtol=0, atol=1e-12)
    assert m.D(q)[0, 1, 1] - plain.D(q)[0, 1, 1] == pytest.approx(0.7 * (0.81 + 0.01) + 0.003, abs=1e-12)
    pytest.importorskip("pinocchio")
    from pinocchio_ref import assert_matches_pinocchio

    assert_matches_pinocchio(m, zip(q, q[::-1], -q))


def test_cache_warm_start_and_corrupt_file(tmp_path, monkeypatch):
    monkeypatch.setenv("ZETAGEN_CACHE_DIR", str(tmp_path))
    from generator import cache

    robot = generator.load_robot("bartoszewicz3")
    cold = generator.exact_model(robot)
    path = cache.path(robot)
    assert path.is_file() and not list(tmp_path.glob("*.tmp"))
    warm = generator.exact_model(robot)
    assert warm.basis == cold.basis and warm.coefficients == cold.coefficients and warm.indices == cold.indices
    assert np.array_equal(warm.K, cold.K) and np.array_equal(warm.K_last, cold.K_last)
    path.write_bytes(b"not an npz")  # a damaged cache is rebuilt, never trusted
    again = generator.exact_model(robot)
    assert np.array_equal(again.K, cold.K)
    # a different file (one number changed) gets a different key
    text = (generator.robot.resources.files("generator.robots") / "bartoszewicz3.toml").read_text().replace("mass = 3.5", "mass = 3.6")
    other = generator.robot.parse_robot(text.encode(), "other.toml")
    assert cache.key(other) != cache.key(robot)


def test_numpys_huge_page_advice_is_off_where_it_stalls(tmp_path):
    """generator.memory: the kernel's defrag setting read right, and numpy's advice turned off on import
    where faults would compact synchronously, unless the user set NUMPY_MADVISE_HUGEPAGE."""
    import os
    import subprocess
    import sys

    from generator.memory import compacts_synchronously

    for text, stalls in (("always defer defer+madvise [madvise] never\n", True), ("always defer [defer+madvise] madvise never\n", True),
                         ("[always] defer defer+madvise madvise never\n", False), ("always [defer] defer+madvise madvise never\n", False)):
        (tmp_path / "defrag").write_text(text)
        assert compacts_synchronously(str(tmp_path / "defrag")) is stalls
    assert compacts_synchronously(str(tmp_path / "missing")) is False
    code = "import generator, numpy, os; print(numpy._core.multiarray._get_madvise_hugepage(), os.environ.get('NUMPY_MADVISE_HUGEPAGE'))"
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    for user, expect in ((None, "False 0" if compacts_synchronously() else "True None"), ("1", "True 1")):
        if user is not None:
            env["NUMPY_MADVISE_HUGEPAGE"] = user
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env).stdout.strip()
        assert out == expect
