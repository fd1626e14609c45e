"""The generated C: IR, printer, templates, host-in-the-loop verification and the compile gates."""
import hashlib
import json
import os
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from conftest import ROBOTS, ROOT, VERIFY_TOOLS, executed_ops, needs, needs_verify, rounding_tolerance

import generator
from firmware_sim.cbuild import STRICT, CController
from generator.app.verify import check_compilers, check_op_count, verify
from generator import ir
from generator.control import make_gains
from generator.control.factory import default_zeta, make_law
from generator.control.symbolic import Expansion, symbols
from generator.lowering import build
from generator.emit import exact_ops, render, write
from generator.printer import literal

@pytest.fixture(scope="module")
def arm():
    return generator.exact_model("bartoszewicz3"), generator.load_trajectory("bartoszewicz3_default")


@pytest.fixture(scope="module", params=[("robust", "double"), ("adaptive", "float"), ("exact", "double")])
def generated(request, arm, tmp_path_factory):
    m, traj = arm
    name, scalar = request.param
    law = make_law(name, m, make_gains(3, dt=0.003), traj, zeta=2)
    gen = render(law, name, scalar, None, traj, exact_ops(law))
    out = tmp_path_factory.mktemp(f"{name}_{scalar}")
    write(gen, out)
    return law, gen, out, scalar


@pytest.mark.parametrize("name", ["exact", "robust", "adaptive", "exact-adaptive", "simplified"])
def test_ir_evaluates_to_the_python_law(arm, name):
    m, traj = arm
    law = make_law(name, m, make_gains(3), traj, zeta=2)
    built = build(law)
    assert built.form in built.candidates and len(built.candidates) >= 1
    rng = np.random.default_rng(3)
    for t in (0.3, 1.7, 3.9):
        qr, qdr, qddr = traj.sample(t)
        q, qd = qr + rng.uniform(-0.2, 0.2, 3), qdr + rng.uniform(-0.5, 0.5, 3)
        st = law.initial_state()
        vals = {"q": q, "qd": qd, "qr": qr, "qdr": qdr, "qddr": qddr, "theta": st.copy()}
        ref = law.step(st, q, qd, qr, qdr, qddr)
        out = ir.evaluate(built.program, vals)
        assert np.allclose(out["tau"], ref, rtol=1e-12, atol=1e-12)
        if "theta_next" in out:
            assert np.allclose(out["theta_next"], st, rtol=1e-12, atol=1e-12)


def test_literals():
    assert literal(3.0, "double") == "3.0" and literal(-0.25, "double") == "(-0.25)"
    assert literal(0.1, "float") == "0.1f" and literal(1e-5, "float") == "1e-05f" and literal(2.0, "float") == "2.0f"
    assert float(literal(np.pi, "double")) == np.pi  # round-trips


def test_generated_c_follows_the_rules(generated):
    law, gen, out, scalar = generated
    c = (out / f"{gen.prefix}.c").read_text()
    h = (out / f"{gen.prefix}.h").read_text()
    assert "malloc" not in c and "free(" not in c
    if gen.built.state_size:
        assert f"static const {gen.prefix}_real {gen.prefix}_theta0[{gen.built.state_size}]" in c
    obj = _object(out, gen.prefix)
    # every external symbol carries the prefix, and nothing lives in writable data (no mutable globals)
    externals = subprocess.run(["nm", "-g", "--defined-only", obj], capture_output=True, text=True).stdout
    names = [line.split()[-1] for line in externals.splitlines() if line.strip()]
    assert names and all(n.startswith(gen.prefix + "_") for n in names), names
    kinds = {line.split()[-2] for line in subprocess.run(["nm", obj], capture_output=True, text=True).stdout.splitlines() if line.strip()}
    assert not kinds & set("BbDdCcGgSs"), kinds
    if scalar == "float":
        # float all the way: the strict build (-Wdouble-promotion: no implicit float -> double) has no diagnostic,
        # and the object calls only libm's float functions
        r = subprocess.run(["gcc", *STRICT, "-O2", "-c", str(out / f"{gen.prefix}.c"), "-o", obj + ".strict.o"],
                           capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, r.stderr
        nm = subprocess.run(["nm", "-u", obj + ".strict.o"], capture_output=True, text=True, check=True).stdout
        undefined = {line.split()[-1] for line in nm.splitlines() if line.strip()}
        # gcc fuses a sinf and a cosf of one angle into sincosf
        assert undefined & {"sinf", "cosf", "sincosf"} and not undefined & {"sin", "cos", "sincos", "fabs", "sqrt"}, undefined
    assert f"zeta = {gen.report['zeta']}" in h and gen.report["digest"] in h and "operations per step" in h
    report = json.loads((out / "report.json").read_text())
    for key in ("robot", "n", "p", "zeta", "law", "scalar", "prefix", "dt", "gains", "selected", "bounds", "ops", "ops_exact"):
        assert key in report
    assert set(report["ops"]) >= {"add", "mul", "div", "sqrt", "sin", "cos", "call", "cmp", "total"}


def _object(out, prefix):
    obj = str(out / f"{prefix}.o")
    subprocess.run(["gcc", "-std=c99", "-O2", "-c", str(out / f"{prefix}.c"), "-o", obj], check=True)
    return obj


def test_regeneration_is_byte_identical(generated):
    """Another process, with another string-hash seed (set and dict orders differ), generates the same bytes."""
    law, gen, out, scalar = generated
    code = ("import hashlib, json, generator; from generator.control import make_gains; "
            "from generator.control.factory import make_law; from generator.emit import exact_ops, render; "
            "m = generator.exact_model('bartoszewicz3'); traj = generator.load_trajectory('bartoszewicz3_default'); "
            f"law = make_law({gen.report['law']!r}, m, make_gains(3, dt=0.003), traj, zeta=2); "
            f"gen = render(law, {gen.report['law']!r}, {scalar!r}, None, traj, exact_ops(law)); "
            "print(json.dumps({k: hashlib.sha256(v.encode()).hexdigest() for k, v in gen.files.items()}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=dict(os.environ, PYTHONHASHSEED="1"))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == {k: hashlib.sha256(v.encode()).hexdigest() for k, v in gen.files.items()}


@needs("gcc", "clang", "arm-none-eabi-gcc")
def test_compile_gates(generated):
    _, gen, out, _ = generated
    checks = {c.name: c for c in check_compilers(out, gen.prefix)}
    assert set(checks) == {"gcc strict", "clang strict", "cortex-m4 build", "no allocator"}
    for c in checks.values():
        assert c.passed is True, (c.name, c.detail)
    assert "text" in checks["cortex-m4 build"].detail


@needs("g++")
def test_instrumented_count_equals_the_static_count(generated):
    _, gen, out, _ = generated
    c = check_op_count(out, gen.report)
    assert c.passed, c.detail


def test_c_torque_equals_the_python_law(generated, arm):
    law, gen, out, scalar = generated
    m, traj = arm
    c = CController(out, gen.prefix, scalar)
    rng = np.random.default_rng(1)
    lim = m.robot.position_limits
    for _ in range(200):
        qr = rng.uniform(lim[:, 0], lim[:, 1])
        qdr, qddr = rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        q, qd = qr + rng.uniform(-0.3, 0.3, 3), qdr + rng.uniform(-1, 1, 3)
        a = c.step(c.initial_state(), q, qd, qr, qdr, qddr)
        b = law.step(law.initial_state(), q, qd, qr, qdr, qddr)
        # rounding alone: measured at most 4.5 eps of the largest intermediate, the bound is (operations + inputs) eps,
        # 143 to 263 eps here (the former limits, 1e-10 and 1e-4 of max(1, |tau|), are ~5e5 and ~840 eps)
        values = {"q": q, "qd": qd, "qr": qr, "qdr": qdr, "qddr": qddr, "theta": law.initial_state()}
        assert np.abs(a - b).max() <= rounding_tolerance(gen.built.program, values, scalar)


def test_float_closed_loop_follows_the_double_law(arm, tmp_path):
    """The exact law's float C in the closed loop stays within what its rounding can move the joints
    (verify's own closed-loop limit in float, 1e-2 rad, is the size of the 0.01 rad convergence threshold).

    Linearised about the loop, the error dynamics D s' = -K s + P_qq q_e + d_tau, q_e' = s - P_12 q_e
    (gains multiples of I) decouple in D's eigenvectors into d l^2 + (d P_12 + K) l + (K P_12 - P_qq):
    real negative poles (the discriminant is (d P_12 - K)^2 + 4 d P_qq > 0), so a positive impulse response
    whose integral is the compliance c = 1 / (K P_12 - P_qq). A torque difference bounded by delta per joint
    (conftest.rounding_tolerance at every sample) moves each joint by at most n c delta (the n: from
    per-joint to the modes and back). Measured: 4.5e-8 rad on bartoszewicz3 (T_s = 4 ms) against a bound
    of 3.7e-4 rad; with every float literal 3e-4 off, 6.7e-4 rad, which 1e-2 would pass. (On the PUMA 560,
    T_s = 2 ms, this worst case is 8.1e-3 rad against 1.1e-8 measured: too loose to be worth running there.)"""
    from firmware_sim.loop import simulate
    from firmware_sim.plant import Plant

    m, traj = arm
    law = make_law("exact", m, make_gains(3, dt=0.003), traj)
    gen = render(law, "exact", "float", None, traj, exact_ops(law))
    write(gen, tmp_path)
    c = CController(tmp_path, gen.prefix, "float")
    g = law.gains
    a, b = (simulate(Plant(m), ctl.step, traj, float(traj.tf), g.dt, 0.001, 0.2, state=ctl.initial_state()) for ctl in (c, law))
    assert not a.diverged and not b.diverged and len(a.t) == len(b.t)
    delta = max(rounding_tolerance(gen.built.program, {"q": a.q[k], "qd": a.qd[k], "qr": a.qr[k], "qdr": a.qdr[k],
                                                        "qddr": a.qddr[k], "theta": []}, "float") for k in range(len(a.t)))
    K, P12, Pqq = (float(x[0, 0]) for x in (g.feedback, g.P12, g.Pqq))
    assert all(np.array_equal(x, x[0, 0] * np.eye(3)) for x in (g.feedback, g.P12, g.Pqq))  # the argument's premise
    assert np.abs(a.q - b.q).max() <= m.n * delta / (K * P12 - Pqq)


@needs_verify
def test_verify_passes_everything(generated):
    _, gen, out, _ = generated
    checks = verify(out)
    assert all(c.passed is True for c in checks), [(c.name, c.outcome, c.detail) for c in checks if c.passed is not True]
    assert not checks.not_applicable
    names = {c.name for c in checks}
    assert {"regenerate", "gcc strict", "torques", "closed loop", "sanitizers", "operation count"} <= names


@needs("gcc")
def test_verify_notices_an_edited_file(generated, tmp_path):
    _, gen, out, _ = generated
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    c = copy / f"{gen.prefix}.c"
    c.write_text(c.read_text().replace("tau[0] =", "tau[0] = 1.0 +", 1))
    checks = {ch.name: ch for ch in verify(copy)}
    assert checks["regenerate"].passed is False and checks["torques"].passed is False


@needs_verify
def test_cli_generate_and_verify(tmp_path):
    def zetagen(*args):
        return subprocess.run(["python3", "-m", "generator", *args], cwd=ROOT, capture_output=True, text=True)

    out = zetagen("generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--dt", "0.003", "--prefix", "arm2", "--out", str(tmp_path / "g"))
    assert out.returncode == 0, out.stderr
    assert {p.name for p in (tmp_path / "g").iterdir()} == {"arm2.h", "arm2.c", "arm2.mk", "arm2.cmake", "README.md", "report.json"}
    v = zetagen("verify", str(tmp_path / "g"))
    assert v.returncode == 0, v.stdout + v.stderr
    assert "all checks passed" in v.stdout
    # verify leaves its table in the folder, with the digests of the files it checked (hashed here by hashlib
    # directly); regenerating the same bytes keeps the record, a controller with other gains removes it
    import hashlib

    record = (tmp_path / "g" / "verification.txt").read_text()
    assert v.stdout.strip().splitlines()[0] in record and "all checks passed" in record
    c_hash = hashlib.sha256((tmp_path / "g" / "arm2.c").read_bytes()).hexdigest()
    assert f"{c_hash}  arm2.c" in record
    same = zetagen("generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--dt", "0.003", "--prefix", "arm2", "--out", str(tmp_path / "g"))
    assert same.returncode == 0 and (tmp_path / "g" / "verification.txt").read_text() == record, same.stderr
    other = zetagen("generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--dt", "0.002", "--prefix", "arm2",
                    "--out", str(tmp_path / "g"), "--overwrite")
    assert other.returncode == 0, other.stderr
    assert not (tmp_path / "g" / "verification.txt").exists() and "removed" in other.stderr
    for extra, field in ((["--law", "robust"], "--zeta"), (["--law", "exact", "--prefix", "9x"], "--prefix"),
                         (["--law", "exact", "--scalar", "half"], "--scalar"), (["--law", "exact"], "--dt")):
        bad = zetagen("generate", "bartoszewicz3", *extra, "--out", str(tmp_path / "bad"))
        assert bad.returncode == 2 and field in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
        assert not (tmp_path / "bad").exists()


@needs_verify
def test_puma560_exact_law_takes_the_recursion_and_verifies(tmp_path):
    """The cheapest exact form for the 6-joint arm is the modified recursion; its C equals its Python law."""
    from generator.lowering import cheapest_exact

    m = generator.exact_model("puma560")
    traj = generator.load_trajectory("puma560_default")
    law, built = cheapest_exact(m, make_gains(6, W=10.0))
    assert law.coriolis == "slotine-li" and built.form == "slotine-li"
    # issue 5's target: fewer than the 1165 of Armstrong, Khatib and Burdick's explicit model
    assert built.program.ops()["total"] < 1165
    assert built.program.ops()["total"] < min(c["total"] for k, c in build(make_law("exact", m, make_gains(6, W=10.0), traj)).candidates.items())
    gen = render(law, "exact", "double", None, traj, exact_ops(law))
    write(gen, tmp_path)
    checks = {c.name: c for c in verify(tmp_path)}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}


def _c_equals_law(c: CController, law, m, seed: int, program) -> None:
    """The compiled step gives the law's torques to rounding (conftest.rounding_tolerance of its IR `program`)
    at 100 random states near the limits' box."""
    rng = np.random.default_rng(seed)
    for _ in range(100):
        qr = rng.uniform(m.robot.position_limits[:, 0], m.robot.position_limits[:, 1])
        q, qd, qdr, qddr = qr + rng.uniform(-0.1, 0.1, m.n), rng.normal(size=m.n), rng.normal(size=m.n), rng.normal(size=m.n)
        a, b = c.step(c.initial_state(), q, qd, qr, qdr, qddr), law.step(law.initial_state(), q, qd, qr, qdr, qddr)
        values = {"q": q, "qd": qd, "qr": qr, "qdr": qdr, "qddr": qddr, "theta": law.initial_state()}
        assert np.abs(a - b).max() <= rounding_tolerance(program, values, "double")


@needs("gcc")
def test_prismatic_joints_generate_and_match(tmp_path):
    """Monomials of a prismatic coordinate print as products; the C equals the Python law."""
    m, traj = _arm_and_trajectory("rp", tmp_path)
    for name in ("exact", "robust"):
        law = make_law(name, m, make_gains(3, dt=0.002), traj, zeta=3)
        gen = render(law, name, "double", "rp", traj, exact_ops(law))
        out = tmp_path / name
        write(gen, out)
        assert check_compilers(out, "rp")[0].passed is True
        _c_equals_law(CController(out, "rp"), law, m, 2, gen.built.program)


@needs(*VERIFY_TOOLS)
@pytest.mark.parametrize("name, scalar", [("adaptive", "double"), ("robust", "float")])
def test_a_long_step_split_into_parts_computes_the_same(arm, name, scalar, tmp_path, monkeypatch):
    """A step longer than printer.SEGMENT statements is printed as parts passing what crosses them in an
    array (gcc cannot optimise a 369329-statement function in reasonable time). With SEGMENT = 37 the
    bartoszewicz3 laws split into many parts: the C still passes the strict compiles and the instrumented
    count, and gives the unsplit step's torques (and adaptive estimates) to the last bit."""
    from generator import printer

    m, traj = arm
    law = make_law(name, m, make_gains(3, dt=0.003), traj, zeta=2)
    whole = render(law, name, scalar, None, traj, exact_ops(law))
    write(whole, tmp_path / "whole")
    monkeypatch.setattr(printer, "SEGMENT", 37)
    split = render(law, name, scalar, None, traj, exact_ops(law))
    write(split, tmp_path / "split")
    src = (tmp_path / "split" / f"{split.prefix}.c").read_text()
    assert src.count(f"_PART {split.prefix}_part") >= 5
    assert all(c.passed is True for c in check_compilers(tmp_path / "split", split.prefix, scalar)), "strict compiles"
    # the split C executes exactly the unsplit step's counts (both reports carry the one IR's, so comparing them
    # could not fail)
    assert check_op_count(tmp_path / "split", whole.report).passed
    a, b = CController(tmp_path / "whole", whole.prefix, scalar), CController(tmp_path / "split", split.prefix, scalar)
    rng = np.random.default_rng(4)
    sa, sb = a.initial_state(), b.initial_state()
    for _ in range(50):
        q, qd, qr, qdr, qddr = (rng.uniform(-2, 2, 3) for _ in range(5))
        ta, tb = a.step(sa, q, qd, qr, qdr, qddr), b.step(sb, q, qd, qr, qdr, qddr)
        assert np.array_equal(ta, tb) and (name != "adaptive" or np.array_equal(a.theta(sa), b.theta(sb)))



def _arm_and_trajectory(robot, tmp_path):
    """A small shipped robot with its trajectory, or "rp": the prismatic arm (monomials in its basis)."""
    if robot != "rp":
        m = generator.exact_model(robot)
        return m, generator.load_trajectory(generator.default_trajectory(robot), m.robot)
    from conftest import PRISMATIC_ROBOT

    (tmp_path / "rp.toml").write_text(PRISMATIC_ROBOT)
    m = generator.exact_model(str(tmp_path / "rp.toml"), use_cache=False)
    (tmp_path / "t.toml").write_text('kind = "quintic"\nwaypoints = [[0.0, 0.1, 0.0], [0.8, 0.35, -1.0]]\ndurations = [2.0]\n')
    return m, generator.load_trajectory(tmp_path / "t.toml", m.robot)


@pytest.mark.parametrize("robot", ROBOTS + ["rp"])
def test_table_stages_compute_what_the_straight_line_does(robot, tmp_path):
    """The table form (ir.Basis, ir.Product) and the unrolled basis form are the same law: on every small
    shipped robot and the prismatic arm (monomials), ir.evaluate of both agrees to rounding (1e-12 of the
    torque scale: the straight line's CSE reorders the sums) at 20 random states, for the robust law at the
    demo's zeta and for the exact law's basis candidate; the counts are the stages' plus the body's."""
    from generator import lowering

    m, traj = _arm_and_trajectory(robot, tmp_path)
    law = make_law("robust", m, make_gains(m.n, dt=0.002), traj, zeta=default_zeta(m))
    pairs = [(build(law, tables="always").program, build(law, tables="never").program)]
    exact = make_law("exact", m, make_gains(m.n, dt=0.002), traj)
    x = symbols(m.n, exact.gains.P12)
    forms = {}
    for tables in ("always", "never"):
        forms.update(lowering._basis_candidates("x", Expansion(m, m.K, tuple(range(m.p))), x.inputs, x, ca.SX.zeros(m.n), tables))
    pairs.append((forms["basis-table"][0], forms["basis-recurrence"][0]))
    rng = np.random.default_rng(5)
    lim = m.robot.position_limits
    for (table, line), (lw, name) in zip(pairs, ((law, "robust"), (exact, "exact"))):
        assert [type(s).__name__ for s in table.stages] == ["Basis", "Product"] and not line.stages
        assert {n for n, _ in table.inputs} == {"q", "qd", "qr", "qdr", "qddr"}
        # the counts (the stages' formulas plus the body's) are what the table form's C executes in one step
        check = executed_ops(lw, name, table.ops(), tmp_path / name, built=lowering.Built(table, "basis-table"))
        assert check.passed is True, check.detail
        for _ in range(20):
            q = rng.uniform(lim[:, 0], lim[:, 1])
            vals = {"q": q, "qd": rng.normal(size=m.n), "qr": q + rng.uniform(-0.1, 0.1, m.n), "qdr": rng.normal(size=m.n),
                    "qddr": rng.normal(size=m.n)}
            a, b = np.array(ir.evaluate(table, vals)["tau"]), np.array(ir.evaluate(line, vals)["tau"])
            assert np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())


@needs_verify
@pytest.mark.parametrize("robot, scalar", [("bartoszewicz3", "double"), ("puma560", "float"), ("rp", "double")])
def test_a_table_form_controller_verifies(robot, scalar, tmp_path):
    """The table form through C: strict compiles, the Cortex-M4 build, the instrumented count (the loops
    execute exactly the stages' counts), the torques against the Python law, the closed loop and the
    sanitizers; its C is loops over constant tables (no cos of a joint combination)."""
    m, traj = _arm_and_trajectory(robot, tmp_path)
    law = make_law("robust", m, make_gains(m.n, dt=0.002), traj, zeta=default_zeta(m))
    gen = render(law, "robust", scalar, None, traj, exact_ops(law), tables="always")
    out = tmp_path / "ctl"
    write(gen, out)
    src = (out / f"{gen.prefix}.c").read_text()
    assert gen.report["form"] == "basis-table" and gen.report["tables"] == "always"
    assert f"static const {gen.prefix}_real {gen.prefix}_alpha_value[" in src and f"{gen.prefix}_phi(q, phi);" in src
    assert not any(f"{gen.prefix.upper()}_cos(t" in line for line in src.splitlines())  # no combination's cos
    if robot == "rp":  # no shipped trajectory to close the loop on: the C against the law, and the strict compiles
        assert all(c.passed is True for c in check_compilers(out, gen.prefix)) and check_op_count(out, gen.report).passed
        _c_equals_law(CController(out, gen.prefix), law, m, 6, gen.built.program)
        return
    checks = {c.name: c for c in verify(out)}
    assert all(c.passed is True for c in checks.values()), {k: c.detail for k, c in checks.items()}
    assert checks["operation count"].passed and checks["closed loop"].passed and checks["regenerate"].passed


def test_tables_auto_takes_the_table_form_above_TABLE(arm, monkeypatch):
    """--tables auto: the straight line up to lowering.TABLE nonzero coefficients, the tables above."""
    from generator import lowering

    m, traj = arm
    law = make_law("robust", m, make_gains(3, dt=0.003), traj, zeta=2)
    nnz = int(np.count_nonzero(law.simplified.K[:, law.simplified.used_functions()]))
    monkeypatch.setattr(lowering, "TABLE", nnz)
    assert build(law).form in ("basis-direct", "basis-recurrence")
    monkeypatch.setattr(lowering, "TABLE", nnz - 1)
    assert build(law).form == "basis-table" and build(law, tables="never").form != "basis-table"


@pytest.mark.parametrize("args, field", [(["--tables", "sometimes"], "--tables"),
                                         (["--tables", "always", "--scalar", "q"], "--tables")])
def test_cli_tables_errors(tmp_path, args, field):
    import sys

    r = subprocess.run([sys.executable, "-m", "generator", "generate", "bartoszewicz3", "--law", "robust", "--zeta", "2",
                        "--dt", "0.003", *args, "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and field in r.stderr and "Traceback" not in r.stderr and not (tmp_path / "o").exists()


@needs_verify
def test_a_split_table_form_step_computes_the_same(arm, tmp_path, monkeypatch):
    """A table-form step whose body is split into parts passes the stages' arrays to them: the same torques."""
    from generator import printer

    m, traj = arm
    law = make_law("robust", m, make_gains(3, dt=0.003), traj, zeta=2)
    whole = render(law, "robust", "double", None, traj, exact_ops(law), tables="always")
    write(whole, tmp_path / "whole")
    monkeypatch.setattr(printer, "SEGMENT", 37)
    split = render(law, "robust", "double", None, traj, exact_ops(law), tables="always")
    write(split, tmp_path / "split")
    src = (tmp_path / "split" / f"{split.prefix}.c").read_text()
    assert src.count(f"_PART {split.prefix}_part") >= 3 and f"const {split.prefix}_real alpha[]" in src
    assert all(c.passed is True for c in check_compilers(tmp_path / "split", split.prefix)), "strict compiles"
    assert check_op_count(tmp_path / "split", split.report).passed
    a, b = CController(tmp_path / "whole", whole.prefix), CController(tmp_path / "split", split.prefix)
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, qd, qr, qdr, qddr = (rng.uniform(-2, 2, 3) for _ in range(5))
        assert np.array_equal(a.step(a.initial_state(), q, qd, qr, qdr, qddr), b.step(b.initial_state(), q, qd, qr, qdr, qddr))


@needs("gcc")
def test_a_host_build_leaves_no_build_folder_behind(tmp_path):
    """Every CController used to leave its zetagen-build-* folder in the temporary directory (1280 of them, 1 GB,
    after a few days of runs here). A process that built and stepped one leaves nothing in its TMPDIR when it exits,
    and its torque equals the Python law's (1e-9 relative: the emitted expression and CasADi's differ in order)."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    script = """
import numpy as np
import generator
from firmware_sim.cbuild import CController
from generator.control import make_gains
from generator.control.factory import make_law
from generator.emit import exact_ops, render, write
m = generator.exact_model("bartoszewicz3")
traj = generator.load_trajectory("bartoszewicz3_default", m.robot)
law = make_law("exact", m, make_gains(3, dt=0.003), traj)
gen = render(law, "exact", "double", None, traj, exact_ops(law))
write(gen, "c")
c = CController("c", gen.prefix)
q, qd, qr, z = np.full(3, 0.3), np.full(3, 0.1), np.full(3, 0.25), np.zeros(3)
a, b = c.step(c.initial_state(), q, qd, qr, z, z), law.step(law.initial_state(), q, qd, qr, z, z)
assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max()), (a, b)
import tempfile, os
assert any(p.startswith("zetagen-build-") for p in os.listdir(tempfile.gettempdir()))  # made, while running
"""
    env = dict(os.environ, TMPDIR=str(scratch), PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert list(scratch.iterdir()) == []
