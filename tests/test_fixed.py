"""Fixed-point controllers (--scalar q) and the sine table (--trig lut)."""
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, needs, needs_verify

import generator
from firmware_sim.cbuild import CController
from generator.app.verify import verify
from generator.fixed import LUT_BITS, lut_error

# one worker runs this file: its module fixtures are built once (pyproject: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("fixed")

needs_gcc = needs("gcc")


def zetagen(*args):
    return subprocess.run([sys.executable, "-m", "generator", *args], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def fixed_dirs(tmp_path_factory):
    """Fixed-point controllers: bartoszewicz3 exact, robust and adaptive, puma560 exact (T_s = 2 ms)."""
    out = {}
    for name, robot, extra in (("b-exact", "bartoszewicz3", ["--law", "exact"]),
                               ("b-robust", "bartoszewicz3", ["--law", "robust", "--zeta", "2"]),
                               ("b-adaptive", "bartoszewicz3", ["--law", "adaptive", "--zeta", "2"]),
                               ("p-exact", "puma560", ["--law", "exact"])):
        d = tmp_path_factory.mktemp(name)
        r = zetagen("generate", robot, *extra, "--scalar", "q", "--dt", "0.002", "--out", str(d))
        assert r.returncode == 0, r.stderr
        out[name] = d
    return out


@needs_verify
@pytest.mark.parametrize("name", ["b-exact", "b-robust", "b-adaptive", "p-exact"])
def test_fixed_point_controller_verifies(fixed_dirs, name):
    """Every check passes: strict compiles, Cortex-M3 soft-float with no floating-point runtime, the torque within the
    generator's bound over the envelope, the analysed ranges covering the closed loop's (the adaptive estimates' too),
    RMS within 10 % of the double law at payloads 0.8, 1 and 1.2 without saturation, sanitizers."""
    result = verify(fixed_dirs[name])
    checks = {c.name: c for c in result}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}
    # the instrumented count does not apply to integer code: named as such, not run and not counted as a pass
    assert [n for n, _ in result.not_applicable] == ["operation count"] and "operation count" not in checks
    for key in ("torques", "ranges", "closed loop", "no floating point", "gcc strict"):
        assert checks[key].passed, (key, checks[key].detail)
    rep = json.loads((fixed_dirs[name] / "report.json").read_text())
    fx = rep["fixed"]
    assert fx["min_headroom_bits"] >= 1.0 and all(0 <= v["frac"] <= 60 for v in fx["variables"])
    # the counts the C itself shows, one construct per operation: every saturating store calls _sat or _shl and every
    # input's clamp _clamp (two comparisons), every table sine _sin, every min, max and |x| is a ?:, every sign a call of
    # _sign (two comparisons) (add, mul and shift have no construct of their own in the text: an aligning multiply by
    # 2^k is a shift, a constant's may be a power of 2)
    P = rep["prefix"]
    src = (fixed_dirs[name] / f"{P}.c").read_text()
    step = src[src.index(f"void {P}_step("):]
    step = step[:step.index("\n}\n")]
    clamps = step.count(f"{P}_clamp(")
    assert fx["ops"]["sat"] == step.count(f"{P}_sat(") + step.count(f"{P}_shl(") + clamps
    assert fx["ops"]["lut"] == step.count(f"{P}_sin(")
    assert fx["ops"]["cmp"] == step.count("?") + 2 * step.count(f"{P}_sign(") + 2 * clamps
    # each input element the step reads is clamped once, before anything reads it; on these controllers the analysis
    # proves every store in range (the "ranges" check above measured the closed loop's values inside the analysed
    # intervals), so no store saturates
    reads = {m.group(0) for m in re.finditer(r"\b(?:q|qd|qr|qdr|qddr|s->theta)\[\d+\]", step[step.index("{"):])}
    assert clamps == len(reads) and step.index(f"{P}_clamp(") < step.index("const int32_t t0 ")
    assert step.count(f"{P}_sat(") + step.count(f"{P}_shl(") == 0


@needs_gcc
def test_outside_the_envelope_clamps_and_flags(tmp_path):
    """A controller analysed for a sixteenth of the envelope, run on the whole trajectory: the step raises the flag
    exactly when an input lies outside, and its torque is the double law's at the inputs clamped to the envelope
    (no wrap-around: the analysis then holds)."""
    from generator.control import make_gains
    from generator.lowering import cheapest_exact
    from generator.fixed import envelope
    from generator.emit import render, write

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    law, built = cheapest_exact(m, make_gains(3, dt=0.002))
    small = {k: (lo / 16, hi / 16) for k, (lo, hi) in envelope(law, traj).items()}
    write(render(law, "exact", "q", None, traj, built=built, envelope_q=small), tmp_path)
    c = CController(tmp_path, "bartoszewicz3", "q")
    rail = (2**31 - 1) * 2.0 ** -c.frac["tau"]
    flagged = 0
    for t in np.linspace(0.0, traj.tf, 50):
        qr, qdr, qddr = traj.sample(t)
        q, qd = qr + 0.1, qdr - 0.3
        inside = all(np.all((x >= small[k][0]) & (x <= small[k][1]))
                     for k, x in (("q", q), ("qd", qd), ("qr", qr), ("qdr", qdr), ("qddr", qddr)))
        st = c.initial_state()
        got = c.step(st, q, qd, qr, qdr, qddr)
        flagged += int(st.saturation)
        assert bool(st.saturation) == (not inside)
        assert np.all(np.abs(got) <= rail)
        clip = {k: np.clip(x, *small[k]) for k, x in (("q", q), ("qd", qd), ("qr", qr), ("qdr", qdr), ("qddr", qddr))}
        want = law.step(law.initial_state(), clip["q"], clip["qd"], clip["qr"], clip["qdr"], clip["qddr"])
        # the generator's error bound over the envelope (the exact law has no sign term, so it holds everywhere in
        # it); the clamp bound's rounding to the input's Q format is the input quantisation that bound already covers
        bound = np.asarray(json.loads((tmp_path / "report.json").read_text())["fixed"]["error_bound"]["tau"])
        assert np.all(np.abs(got - want) <= bound), (t, got - want, bound)
    assert flagged > 0
    mid = {k: 0.5 * (lo + hi) for k, (lo, hi) in small.items()}  # and inside it: no flag, the double law's torque
    st = c.initial_state()
    got = c.step(st, mid["q"], mid["qd"], mid["qr"], mid["qdr"], mid["qddr"])
    assert not st.saturation
    assert np.all(np.abs(got - law.step(law.initial_state(), mid["q"], mid["qd"], mid["qr"], mid["qdr"], mid["qddr"])) <= bound)


@needs_gcc
def test_saturating_helpers_clamp_and_round(tmp_path, monkeypatch):
    """The helpers: the input clamp returns its bound beyond it and sets the flag; a store the analysis could not
    prove (forced here on every store) saturates at +-(2^31 - 1) and sets the flag (no wrap-around); right shifts
    round to nearest, halves up."""
    from generator.control import make_gains
    from generator.emit import render, write
    from generator.fixed import Plan
    from generator.lowering import cheapest_exact

    monkeypatch.setattr(Plan, "proved", lambda self, i, f=None: False)
    m = generator.exact_model("bartoszewicz3")
    law, built = cheapest_exact(m, make_gains(3, dt=0.002))
    write(render(law, "exact", "q", None, generator.load_trajectory("bartoszewicz3_default"), built=built), tmp_path)
    body = """    uint32_t f = 0u;
    long long r[16];
    r[0] = bartoszewicz3_sat(INT64_C(1) << 40, &f); r[1] = (long long)f; f = 0u;
    r[2] = bartoszewicz3_sat(-(INT64_C(1) << 40), &f); r[3] = (long long)f; f = 0u;
    r[4] = bartoszewicz3_sat(INT64_C(2147483647), &f); r[5] = (long long)f;
    r[6] = bartoszewicz3_rs(5, 1); r[7] = bartoszewicz3_rs(-5, 1); r[8] = bartoszewicz3_rs(-6, 2); r[9] = bartoszewicz3_rs(7, 2);
    r[10] = bartoszewicz3_clamp(-7, -5, 9, &f); r[11] = (long long)f; f = 0u;
    r[12] = bartoszewicz3_clamp(10, -5, 9, &f); r[13] = (long long)f; f = 0u;
    r[14] = bartoszewicz3_clamp(9, -5, 9, &f); r[15] = (long long)f;
    for (int k = 0; k < 16; ++k) printf("%lld ", r[k]);
    printf("\\n");"""
    out = _harness(tmp_path, tmp_path, "bartoszewicz3", body, parse=str).split()
    assert [int(v) for v in out] == [2**31 - 1, 1, -(2**31 - 1), 1, 2**31 - 1, 0, 3, -2, -1, 2, -5, 1, 9, 1, 9, 0]


def _harness(tmp_path, d, prefix, body, parse=float):
    src = tmp_path / "lut.c"
    src.write_text(f'#include <math.h>\n#include <stdio.h>\n#include "{d / (prefix + ".c")}"\n'
                   f"int main(void) {{\n{body}\n    return 0;\n}}\n")
    exe = tmp_path / "lut"
    r = subprocess.run(["gcc", "-std=c99", "-O2", f"-I{d}", str(src), "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return parse(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout)


@needs_gcc
def test_fixed_sine_table_meets_its_stated_error(fixed_dirs, tmp_path):
    """The Q30 table's interpolation, over 2^22 phases of a turn (every 1024th phase step), stays within lut_error."""
    d = fixed_dirs["b-exact"]
    body = """    double worst = 0.0;
    unsigned long k;
    for (k = 0; k < 4194304ul; ++k) {
        const uint32_t ph = (uint32_t)(k * 1024ul + (k % 1021ul));
        const double v = (double)bartoszewicz3_sin(ph) / 1073741824.0;
        const double e = fabs(v - sin(6.283185307179586 * (double)ph / 4294967296.0));
        if (e > worst) worst = e;
    }
    printf("%.17g\\n", worst);"""
    worst = _harness(tmp_path, d, "bartoszewicz3", body)
    assert 0 < worst <= lut_error(LUT_BITS)
    assert worst > 0.5 * (2 * np.pi / 2**LUT_BITS) ** 2 / 8  # and the stated error is not loose by more than 2x


@needs_verify
def test_float_sine_table_verifies_and_meets_its_error(tmp_path):
    d = tmp_path / "f"
    r = zetagen("generate", "bartoszewicz3", "--law", "exact", "--scalar", "float", "--trig", "lut", "--dt", "0.002",
                "--out", str(d))
    assert r.returncode == 0, r.stderr
    src = (d / "bartoszewicz3.c").read_text()
    assert "sinf(" not in src and "cosf(" not in src and "#include <math.h>" not in src
    body = """    double worst = 0.0;
    long k;
    for (k = -2000000; k <= 2000000; ++k) {
        const float x = (float)k * 5e-6f;
        const double e = fabs((double)bartoszewicz3_lut(x, 0.0f) - sin((double)x));
        const double c = fabs((double)bartoszewicz3_lut(x, 0.25f) - cos((double)x));
        if (e > worst) worst = e;
        if (c > worst) worst = c;
    }
    printf("%.17g\\n", worst);"""
    worst = _harness(tmp_path, d, "bartoszewicz3", body)
    assert worst <= lut_error(LUT_BITS) + 1e-6
    checks = {c.name: c for c in verify(d)}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}


@needs_verify
@pytest.mark.parametrize("tables", ["never", "always"])
def test_double_sine_table_verifies_against_the_same_table(tmp_path, tables):
    """A double controller with --trig lut (straight-line and table form) is checked against its IR with the
    table's Python twin (printer.table_trig): bit for bit, where libm's law differs by ~1e-5 of the torques
    (more than the double check's 1e-10); a wrong interpolation fails the check."""
    from generator.app.verify import check_torques

    d = tmp_path / "d"
    r = zetagen("generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--trig", "lut", "--tables", tables,
                "--dt", "0.003", "--out", str(d))
    assert r.returncode == 0, r.stderr
    checks = {c.name: c for c in verify(d)}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}
    assert "difference 0.00e+00 against the IR with the sine table" in checks["torques"].detail
    moved = float(checks["torques"].detail.split("moves them ")[1].split()[0])
    assert 1e-10 < moved <= 1e-3  # the table does move the torques, by about its own error
    from generator.app.verify import rebuild
    from generator.emit import render

    report = json.loads((d / "report.json").read_text())
    law, m, traj = rebuild(report)
    prog = render(law, "robust", "double", None, traj, trig="lut", tables=tables).built.program
    src = (d / "bartoszewicz3.c").read_text()
    bad = d.parent / "bad"
    bad.mkdir()
    for f in d.iterdir():
        (bad / f.name).write_text(f.read_text())
    (bad / "bartoszewicz3.c").write_text(src.replace(" + quarter;", " - quarter;", 1))  # cos turns into -cos
    assert (bad / "bartoszewicz3.c").read_text() != src
    wrong = check_torques(CController(bad, "bartoszewicz3"), law, traj, m, "double", np.random.default_rng(0), prog)
    assert wrong.passed is False, wrong.detail


@pytest.mark.parametrize("extra, field", [
    (["--law", "robust", "--zeta", "2", "--scalar", "q", "--workspace"], "--scalar"),
    (["--law", "exact", "--scalar", "q", "--trig", "libm"], "--trig"),
    (["--law", "exact", "--trig", "table"], "--trig"),
    (["--law", "exact", "--scalar", "q15"], "--scalar"),
])
def test_fixed_point_errors(tmp_path, extra, field):
    r = zetagen("generate", "bartoszewicz3", *extra, "--dt", "0.002", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()


def test_estimates_envelope_holds_the_true_parameters_and_the_lyapunov_radius():
    """The adaptive estimates' envelope contains the true parameters of every payload in the set, with room
    around them, and the estimates of a closed loop at the payload set's ends stay inside it."""
    from firmware_sim.loop import simulate
    from firmware_sim.plant import Plant
    from generator.control import make_gains
    from generator.control.factory import make_law
    from generator.fixed import envelope

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    g = make_gains(3, dt=0.002)
    law = make_law("adaptive", m, g, traj, 2)
    lo, hi = envelope(law, traj)["theta"]
    th0 = law.initial_state()
    assert np.all(lo < th0) and np.all(th0 < hi)
    for scale in (0.8, 1.2):
        run = simulate(Plant(m, scale), law.step, traj, traj.tf, g.dt, 0.001, 0.2, state=law.initial_state())
        S = np.array(run.states)
        assert np.all(S >= lo) and np.all(S <= hi)


def test_exact_adaptive_estimates_envelope_is_the_payload_set_plus_one_radius():
    """The exact-adaptive law's fixed-point envelope of theta_hat (fixed.theta_envelope, written to report.json) is
    the true parameters over the payload set, each widened by one Lyapunov radius r. The true parameters are
    found independently of theta's index arithmetic: by name (the last link's ten, LINK_PARAMS suffixed with n)
    scaled by c, and confirmed against the plant's own recursion (Newton-Euler) at that payload. puma560_3: its
    armatures and frictions are nonzero (bartoszewicz3's are zero, so a slice that scaled them too was invisible)."""
    import casadi as ca
    from conftest import random_states

    from generator.control import make_gains
    from generator.control.factory import make_law
    from generator.dynamics import LINK_PARAMS
    from generator.emit import render
    from generator.recursive import inverse_dynamics

    m = generator.exact_model("puma560_3")
    traj = generator.load_trajectory("puma560_3_default")
    g = make_gains(m.n, dt=0.002)
    law = make_law("exact-adaptive", m, g, traj)
    low, high = g.payload_range
    last = np.isin(m.theta_names, [f"{p}{m.n}" for p in LINK_PARAMS])
    assert last.sum() == len(LINK_PARAMS)
    assert np.any(m.theta[~last][-2 * m.n:] != 0)  # the armatures and frictions a wrong slice would scale
    Q, QD, QDD = random_states(m.robot, 40, 5)
    q, qd, qdd = (ca.SX.sym(k, m.n) for k in ("q", "qd", "qdd"))
    true = {}
    for c in (low, high):
        th = np.where(last, c * m.theta, m.theta)
        rnea = np.array(ca.Function("id", [q, qd, qdd], [inverse_dynamics(m.robot, q, qd, qdd, c)]).map(40)(Q.T, QD.T, QDD.T)).T
        got = np.einsum("kij,j->ki", m.Y(Q, QD, QDD), th) - QD @ m.B.T  # the recursion has no viscous friction
        # two evaluations of the same torques, a few hundred operations each: rounding ~1e-14 of the largest,
        # so 1e-12 of it; a scaled armature (0.58 kg m^2 at up to 2x the acceleration limit) would be far outside
        assert np.abs(got - rnea).max() <= 1e-12 * np.abs(rnea).max(), c
        true[c] = th
    T = np.array(list(true.values()))
    gen = render(law, "exact-adaptive", "q", None, traj)
    lo, hi = (np.array(v) for v in gen.report["fixed"]["envelope"]["theta"])
    # alpha is affine in the scale, so the parameters over [low, high] span exactly the two ends
    spread = T.max(axis=0) - T.min(axis=0)
    room = (hi - lo) - spread  # 2 r on every entry
    r = room[0] / 2
    # lo = min - r and hi = max + r: four roundings, each within eps of the largest magnitude (8 eps: twice that)
    tol = 8 * np.finfo(float).eps * max(np.abs(T).max(), r)
    assert np.all(np.abs(room - 2 * r) <= tol), (room - 2 * r)
    assert np.all(np.abs(0.5 * (lo + hi) - 0.5 * (T.max(axis=0) + T.min(axis=0))) <= tol)
    # r is the Lyapunov radius: V(0) holds at least the estimates' own term at the worse payload end (Eq. 47)
    P = np.linalg.inv(law.Ptheta_inv)
    term = max(0.5 * float((law.initial_state() - th) @ P @ (law.initial_state() - th)) for th in T)
    assert r >= np.sqrt(2 * term / np.linalg.eigvalsh(0.5 * (P + P.T)).min()) > 0


def test_error_bound_grows_with_coarser_inputs():
    """The propagated bound is the formats' doing: dropping input precision raises it (and never lowers it)."""
    from generator.control import make_gains
    from generator.lowering import cheapest_exact
    from generator.fixed import analyse, envelope

    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    law, built = cheapest_exact(m, make_gains(3, dt=0.002))
    env = envelope(law, traj)
    base = analyse(built.program, env)
    wide = {k: (lo * 64, hi * 64) for k, (lo, hi) in env.items()}  # six bits fewer for every input
    coarse = analyse(built.program, wide)
    assert np.all(coarse.output_error["tau"] > base.output_error["tau"])
    assert min(coarse.input_frac.values()) <= min(base.input_frac.values()) - 6
