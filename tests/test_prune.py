"""Cost-aware pruning (generator.prune): certified bounds, the front, the budget, and the PUMA 560 target."""
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, executed_ops, needs_verify
from test_control import V_of

import generator
from firmware_sim.loop import simulate
from firmware_sim.plant import Plant
from firmware_sim.runs import run
from generator import bounds as eqs
from generator import prune as P
from generator.app import front as F
from generator.control import make_gains
from generator.control.factory import make_law
from generator.lowering import build

# one worker runs this file: its module fixtures are built once (pyproject: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("prune")


@pytest.fixture(scope="module", params=["bartoszewicz3", "puma560"])
def case(request):
    m = generator.exact_model(request.param)
    traj = generator.load_trajectory(f"{request.param}_default")
    g = make_gains(m.n, dt=0.002)
    errors = eqs.error_set(m, traj.sample(0.0)[0], 0.2, 0.0, g.Pqq, g.Omega)
    base = generator.simplify(m, m.p, traj)
    mo = P.motion(m, traj)
    return m, traj, g, errors, base, mo, P.significance(m, base.K, mo, errors)


@pytest.fixture(scope="module")
def bart_candidates():
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    g = make_gains(3, dt=0.002)
    return (m, traj, g) + F.candidates(m, traj, g, paper_zetas=(1, 2, 3))


def test_pruned_bounds_hold_at_fresh_points(case):
    """At 1e5 fresh points of the trajectory (and of its tube E_q) no coefficient error exceeds its
    proved bound, and the torque error at the reference's velocities stays within the torque bound."""
    m, traj, g, errors, base, mo, sig = case
    rng = np.random.default_rng(42)
    N = 100_000
    t = rng.uniform(0.0, traj.tf, N)
    qr, qdr, qddr = traj.sample(t)
    u = rng.normal(size=(N, m.n))
    u *= (rng.uniform(size=(N, 1)) ** (1 / m.n)) / np.linalg.norm(u, axis=1, keepdims=True)  # uniform in the unit ball
    q_tube = qr + u @ errors.shape.T
    # the basis at the fresh points, once for every threshold (what varies with it is only dK)
    phi_r, phi_tube = m.phi(qr), m.phi(q_tube)
    memo: dict = {}  # as prune.candidates shares it: a row's error already bounded at a larger threshold is not searched again
    for th in (0.2, 0.05, 0.01, 0.001):
        s = P.prune(base, th, sig, errors, memo=memo)
        # exactly the terms whose significance reaches th stay (at 0.2 some go on both robots; on bartoszewicz3
        # every term reaches 0.042 of peak torque, so at 0.01 and 0.001 none does)
        kept = (m.K != 0) & (sig >= th)
        assert np.array_equal(s.K != 0, kept) and s.bounds["pruning"]["terms"] == np.count_nonzero(kept)
        if th == 0.2:  # the largest threshold drops terms on both robots (13 of 28 and 11 of 1198 stay)
            assert np.count_nonzero(kept) < np.count_nonzero(m.K)
        dK = m.K - s.K
        # proved bounds: a fresh point may only reach them within the rounding of evaluating it (1e-9 relative)
        on_traj = np.abs(phi_r @ dK.T).max(axis=0)
        assert np.all(on_traj <= s.bounds["alpha"] * (1 + 1e-9) + 1e-12)
        in_tube = np.abs(phi_tube @ dK.T).max(axis=0)
        assert np.all(in_tube <= s.bounds["Dalpha"] * (1 + 1e-9) + 1e-12)
        # the tube holds the trajectory: its bound is above what was found along it
        assert np.all(s.bounds["Dalpha"] >= s.bounds["alpha_found"] * (1 - 1e-9))
        tb = P.torque_bound(m, s.bounds["Dalpha"], mo)
        # the torque error of the pruned model: its coefficients against the exact ones, through Eq. 1
        D, h, G = generator.model.assemble(m, phi_tube @ dK.T)
        err = np.einsum("kij,kj->ki", D, qddr) + np.einsum("kijl,kj,kl->ki", h, qdr, qdr) + G
        # the motion's peaks are sampled at 2001 instants; 1e-3 covers what lies between samples
        assert np.all(np.abs(err).max(axis=0) <= tb * (1 + 1e-3) + 1e-12)


def test_pruning_drops_what_is_insignificant(case):
    """A higher threshold never keeps more terms, and every dropped term is below it."""
    m, traj, g, errors, base, mo, sig = case
    prev = None
    for th in (1e-4, 1e-3, 1e-2, 1e-1):
        s = P.prune(base, th, sig)  # which terms stay does not depend on the bounds
        kept = s.K != 0
        assert np.all(sig[(m.K != 0) & ~kept] < th)
        if prev is not None:
            assert not np.any(kept & ~prev)
        prev = kept


def test_front_is_monotone_and_dominates(bart_candidates):
    """More operations never give a larger bound on the front, and every candidate is matched or beaten by it."""
    *_, mo, cands = bart_candidates
    fr = F.front(cands, "relative_bound")
    ops = [c.ops["total"] for c in fr]
    vals = [c.relative_bound for c in fr]
    assert ops == sorted(ops) and all(b < a for a, b in zip(vals, vals[1:]))
    for c in cands:
        assert any(f.ops["total"] <= c.ops["total"] and f.relative_bound <= c.relative_bound for f in fr)


def test_the_count_is_the_generated_codes(bart_candidates, tmp_path):
    """The candidate's operation count, by kind, is what its C executes in one step (the instrumented build:
    the C compiled over a counting scalar), not what the IR's counter says again."""
    *_, mo, cands = bart_candidates
    for i, c in enumerate(cands[::5]):
        check = executed_ops(c.law, "robust", c.ops, tmp_path / str(i))
        assert check.passed is True, (c.describe(), check.detail)


@pytest.mark.parametrize("fraction", [0.5, 0.1, 0.02, 0.005, 1e-4])
def test_budget_never_exceeded_and_cheapest(bart_candidates, fraction):
    *_, mo, cands = bart_candidates
    budget = fraction * mo.peak
    c = F.pick(cands, mo.peak, budget)
    assert np.all(c.torque_bound <= budget)
    cheaper = [x for x in cands if x.threshold is not None and x.ops["total"] < c.ops["total"]]
    assert not any(np.all(x.torque_bound <= budget) for x in cheaper)


def test_max_ops_is_respected(bart_candidates):
    *_, mo, cands = bart_candidates
    limit = sorted(c.ops["total"] for c in cands)[len(cands) // 2]
    c = F.pick(cands, mo.peak, max_ops=limit)
    assert c.ops["total"] <= limit
    assert all(x.relative_bound >= c.relative_bound for x in cands if x.threshold is not None and x.ops["total"] <= limit)
    with pytest.raises(ValueError, match="no pruned controller"):
        F.pick(cands, mo.peak, max_ops=5)


def test_constant_rho_bounds_the_braces_along_the_loop(bart_candidates):
    """The constant of bounds.rho_bound is above Eq. 34's state-dependent braces at every sample of a closed loop
    that keeps within the velocity limits (Eq. 30's premise)."""
    m, traj, g, mo, cands = bart_candidates
    c = next(x for x in cands if x.rho == "constant" and x.threshold == 0.01)
    law = c.law
    cl = simulate(Plant(m), law.step, traj, traj.tf, g.dt, 0.001, 0.2)
    assert np.all(np.abs(cl.qd) <= m.robot.velocity_limits)
    qr, qdr, qddr = traj.sample(cl.t)
    qde = cl.qd - qdr
    rho = (law.dB + law.dC) @ np.abs(cl.qd).T + law.dG[:, None] + law.dD @ (np.abs(qddr) + np.abs(qde) @ g.P12.T).T
    assert np.all(rho.T <= law.rho_max)


@pytest.mark.parametrize("rho", ["state", "constant"])
def test_robust_law_on_a_pruned_model_decreases_V(rho):
    """PUMA 560, pruned at 1 % of peak torque, robust law (Eq. 44 bounds), h = T_s = 1 ms: while the run stays
    where the bounds hold (V <= V_max, so q_e in E_q; |qd| within the velocity limits), V falls over every
    20 ms (the sign term chatters from sample to sample) and never jumps by more than 1 % of where it started."""
    m = generator.exact_model("puma560")
    traj = generator.load_trajectory("puma560_default")
    g = make_gains(6, dt=0.001)
    law = make_law("robust", m, g, traj, threshold=0.01, rho=rho)
    cl, _ = run("robust", m, g, traj, 3.0, law=law)
    V = V_of(m, g, cl)
    errors = eqs.error_set(m, traj.sample(0.0)[0], 0.2, 0.0, g.Pqq, g.Omega)
    assert V.max() <= errors.V_max and np.all(np.abs(cl.qd) <= m.robot.velocity_limits)
    assert np.all(np.diff(V[::20]) < 0)
    assert np.diff(V).max() < 0.01 * V[0]


def test_puma560_robust_controller_within_300_operations_tracks_like_the_exact_law():
    """Issue 6's target: a robust PUMA 560 controller of at most 300 operations per step whose RMS tracking
    error is within 10 % of the exact law's, from the 0.2 rad initial error and from rest (T_s = 2 ms)."""
    m = generator.exact_model("puma560")
    traj = generator.load_trajectory("puma560_default")
    g = make_gains(6, dt=0.002)
    law = make_law("robust", m, g, traj, threshold=0.003, rho="constant")
    assert build(law).program.ops()["total"] <= 300
    exact = make_law("exact", m, g, traj)
    plant = Plant(m)
    for e0 in (0.2, 0.0):
        rms = [np.sqrt(np.mean(simulate(plant, lw.step, traj, traj.tf, g.dt, 0.001, e0).qe ** 2)) for lw in (law, exact)]
        assert rms[0] <= 1.1 * rms[1], (e0, rms)


def zetagen(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "generator", *args], capture_output=True, text=True, cwd=cwd or ROOT)


@needs_verify
def test_generate_with_a_budget_verifies(tmp_path):
    out = tmp_path / "b"
    r = zetagen("generate", "bartoszewicz3", "--law", "robust", "--budget", "2%", "--dt", "0.002", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "on the front" in r.stderr
    rep = json.loads((out / "report.json").read_text())
    sel = rep["selection"]
    assert np.all(np.array(sel["torque_bound"]) <= 0.02 * np.array(sel["peak_torque"]))
    assert rep["pruning"]["threshold"] == sel["threshold"] and rep["pruning"]["rho"] == sel["rho"]
    # a relative budget holds on every joint exactly when the worst joint's fraction is within it
    assert not any(f["ops"] < rep["ops"]["total"] and f["relative_bound"] <= 0.02 for f in sel["front"])
    v = zetagen("verify", str(out))
    assert v.returncode == 0, v.stdout + v.stderr


@pytest.mark.parametrize("extra, field", [
    (["--law", "robust", "--budget", "abc"], "--budget"),
    (["--law", "robust", "--budget", "-1%"], "--budget"),
    (["--law", "exact", "--budget", "1%"], "--law"),
    (["--law", "robust", "--max-ops", "3"], "--max-ops"),
    (["--law", "robust", "--budget", "1%", "--workspace"], "--workspace"),
])
def test_budget_errors(tmp_path, extra, field):
    r = zetagen("generate", "bartoszewicz3", *extra, "--dt", "0.002", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()[-1]) > 0 and not (tmp_path / "x").exists()


def test_pareto_command_writes_table_and_plot(tmp_path):
    r = zetagen("pareto", "bartoszewicz3", "--thresholds", "0.2,0.1,0.05,0.01", "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "p" / "pareto.json").read_text())
    assert (tmp_path / "p" / "pareto.png").stat().st_size > 1000
    assert sorted({c["threshold"] for c in data["candidates"]} - {None}) == [0.01, 0.05, 0.1, 0.2]
    front = [c for c in data["candidates"] if c["front_bound"]]
    assert len(front) >= 2 and any(c["threshold"] is None for c in data["candidates"])
    assert "| operations |" in (tmp_path / "p" / "pareto.md").read_text()
    bad = zetagen("pareto", "bartoszewicz3", "--law", "exact", "--out", str(tmp_path / "q"))
    assert bad.returncode == 2 and "--law" in bad.stderr and not (tmp_path / "q").exists()
