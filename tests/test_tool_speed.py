"""Issue 21 item 4's speed-ups give what the slower paths gave, bit for bit.

- `basis.decompose` sums the Christoffel symbols on dense arrays: its h rows are what the term-by-term sums of
  the public `basis.derivative` give on its own D rows;
- `firmware_sim.plant` compiles a much-called interval function to C: the compiled copy returns the CasADi
  machine's bits, a failed compile leaves the machine in use, and no folder is left in the temporary directory;
- `loop.References` (the ζ sweep's shared reference samples) gives `simulate` the trajectory's own values;
- `cbuild.CController` builds one C once per process (verify's host and firmware checks share it, side by side):
  the shared module steps as a fresh build does, and builds in two threads at once succeed.
"""
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from conftest import PRISMATIC_ROBOT, ROOT, needs, random_states

import generator
from firmware_sim import plant as P
from firmware_sim.loop import References, simulate
from generator import basis
from generator.control import make_gains
from generator.control.factory import make_law
from generator.dynamics import build_symbolic, parameter_layout
from generator.robot import load_robot, parse_robot


def christoffel_by_terms(dec: basis.Decomposition, n: int) -> dict:
    """h_ijk as {Term: (2,) coefficients} from dec's D rows, by `basis.derivative` and dictionary sums (the
    implementation the dense one replaced), with the same rounding cut as decompose's (ROUNDING of the D scale)."""
    d_rows = {idx: r for r, (kind, idx) in enumerate(dec.indices) if kind == "d"}
    coef = np.stack([dec.K, dec.K_last], axis=-1)  # (r, p, 2)

    def series(i, j):
        r = d_rows.get((min(i, j), max(i, j)))
        if r is None:
            return {}
        return {t: coef[r, l] for l, t in enumerate(dec.terms) if np.any(coef[r, l])}

    scale = max(np.abs(dec.K[list(d_rows.values())]).max(), 0.0)
    out = {}
    for i in range(n):
        for j in range(n):
            for k in range(j, n):
                acc = {}
                for part, sign in ((basis.derivative(series(i, j), k), 0.5), (basis.derivative(series(i, k), j), 0.5),
                                   (basis.derivative(series(j, k), i), -0.5)):
                    for t, c in part.items():
                        acc[t] = acc[t] + sign * c if t in acc else sign * c
                kept = {t: c for t, c in acc.items() if abs(c[0]) > basis.ROUNDING * scale}
                if kept:
                    out[(i, j, k)] = kept
    return out


@pytest.mark.parametrize("which", ["puma560_3", "ur5", "prismatic"])
def test_dense_christoffel_sums_are_the_term_by_term_ones(which, tmp_path):
    """Every h row of K and K_last equals, with no tolerance, the dictionary sums over its D rows (the D rows kept
    are exactly those the sums start from here, so any difference is the dense path's: a wrong index map, a lost
    term where both derivative rules meet, or another order of the three additions). Revolute and prismatic."""
    if which == "prismatic":
        (tmp_path / "rp.toml").write_text(PRISMATIC_ROBOT)
        robot = load_robot(str(tmp_path / "rp.toml"))
    else:
        robot = load_robot(which)
    sym = build_symbolic(robot)
    _, theta, _ = parameter_layout(robot)
    dec = basis.decompose(sym, robot.revolute, theta)
    expect = christoffel_by_terms(dec, robot.n)
    got = {idx: r for r, (kind, idx) in enumerate(dec.indices) if kind == "h"}
    assert set(got) == set(expect)
    col = {t: l for l, t in enumerate(dec.terms)}
    for idx, r in got.items():
        want = np.zeros((len(dec.terms), 2))
        for t, c in expect[idx].items():
            want[col[t]] = c
        want[:, 1][np.abs(want[:, 1]) <= basis.ROUNDING * max(np.abs(dec.K[[r2 for r2, (k, _) in enumerate(dec.indices)
                                                                              if k == "d"]]).max(), 0.0)] = 0.0
        assert np.array_equal(dec.K[r], want[:, 0]), idx
        assert np.array_equal(dec.K_last[r], want[:, 1]), idx


def compile_now(p: P.Plant, steps: int) -> "P._Interval":
    """The plant's interval function for `steps`, compiled in this thread (what the background thread does)."""
    x, tau = np.zeros(2 * p.n), np.zeros(p.n)
    p.advance(x, tau, 1e-3, steps)
    interval = p._advance[steps]
    interval._compile()
    return interval


def test_compiled_interval_returns_the_casadi_machines_bits():
    """At 400 random states and torques (and a large h, so that every term of RK4 matters) the compiled C and the
    CasADi virtual machine agree bit for bit: the C is the same IEEE operations with no fused multiply-add."""
    m = generator.exact_model("puma560_3")
    interval = compile_now(P.Plant(m, 1.1), 3)
    assert interval._ready is not None, "no C compiler, or the compile failed"
    rng = np.random.default_rng(7)
    q, qd, _ = random_states(m.robot, 400, 3)
    for x in np.hstack([q, qd]):
        tau, h = rng.normal(scale=30.0, size=m.n), float(rng.uniform(1e-4, 2e-2))
        assert np.array_equal(interval._ready(x, tau, h), np.asarray(interval.f(x, tau, h)).ravel())


def test_the_compiled_copy_takes_over_only_after_COMPILE_AFTER_calls_and_changes_no_run(monkeypatch):
    """A closed loop with the compile after 5 calls (it then runs compiled, waited for) gives the arrays, bit for bit,
    of the loop on the CasADi machine alone (compiling switched off)."""
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    law = make_law("exact", m, make_gains(3, W=10.0, dt=0.01), traj)

    def loop(after, compile_):
        monkeypatch.setattr(P, "COMPILE_AFTER", after)
        monkeypatch.setattr(P, "_BUILT", type(P._BUILT)())  # a fresh interval function: its own call count
        monkeypatch.setenv("ZETAGEN_PLANT_COMPILE", "1" if compile_ else "0")
        p = P.Plant(m)
        simulate(p, law.step, traj, 0.1, 0.01, 1e-3, 0.2)  # 10 intervals: the compile starts at the 5th
        interval = p._advance[10]
        if compile_:
            interval._thread.join()
        cl = simulate(p, law.step, traj, None, 0.01, 1e-3, 0.2)
        return interval, np.concatenate([cl.q, cl.qd, cl.tau], axis=1)

    compiled, a = loop(5, True)
    machine, b = loop(5, False)
    assert compiled.compiled is not None and machine.compiled is None
    assert np.array_equal(a, b)


def test_a_failed_compile_leaves_the_machine_and_no_folder(tmp_path):
    """With a compiler that fails (CC=false) the interval stays on the CasADi machine, and the private temporary
    directory is empty after the process exits (the compile's folder and cc's own temporaries go)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = ("import numpy as np, generator\n"
            "from firmware_sim import plant as P\n"
            "p = P.Plant(generator.exact_model('bartoszewicz3'))\n"
            "x, tau = np.zeros(6), np.ones(3)\n"
            "p.advance(x, tau, 1e-3, 2)\n"
            "i = p._advance[2]\n"
            "i._compile()\n"
            "assert i._ready is None\n"
            "P.COMPILE_AFTER = 1\n"  # and one started and cut short by the exit, with a working compiler
            "import os; os.environ.pop('CC')\n"
            "q = P.Plant(generator.exact_model('planar2'))\n"
            "q.advance(np.zeros(4), np.ones(2), 1e-3, 2)\n")
    env = dict(os.environ, TMPDIR=str(tmp), CC="false", PYTHONPATH=str(ROOT))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, cwd=tmp_path, timeout=120)
    assert list(tmp.iterdir()) == []


def test_shared_references_give_the_trajectorys_own_loop():
    """simulate on a References of the trajectory gives the arrays of simulate on the trajectory itself, also for a
    second run on the same References (served from its table) and past t_f (the final position held)."""
    m = generator.exact_model("bartoszewicz3")
    traj = generator.load_trajectory("bartoszewicz3_default")
    law = make_law("exact", m, make_gains(3, W=10.0, dt=0.01), traj)
    refs = References(traj)
    t_final = traj.tf + 0.5
    a = simulate(P.Plant(m), law.step, traj, t_final, 0.01, 1e-3, 0.2)
    for _ in range(2):
        b = simulate(P.Plant(m), law.step, refs, t_final, 0.01, 1e-3, 0.2)
        for k in ("t", "q", "qd", "qr", "qdr", "qddr", "tau"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
    q1, _, _ = refs.sample(0.0)
    q1[:] = 99.0  # a caller writing into what it got changes nothing the next caller gets
    assert np.array_equal(refs.sample(0.0)[0], traj.sample(0.0)[0])


@pytest.fixture(scope="module")
def exact_b3(tmp_path_factory):
    d = tmp_path_factory.mktemp("b3")
    r = subprocess.run([sys.executable, "-m", "generator", "generate", "bartoszewicz3", "--law", "exact", "--dt", "0.003",
                        "--out", str(d / "ctl")], capture_output=True, text=True, cwd=d, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    return d / "ctl"


@needs("gcc")
def test_one_build_serves_every_controller_of_the_same_c(exact_b3, tmp_path):
    """Two controllers of one folder share the compiled module, another flag gets its own, and the shared one's
    torques are, bit for bit, those of a build of its own (build_dir: never shared) at 50 random states."""
    from firmware_sim.cbuild import CController

    a, b = CController(exact_b3, "bartoszewicz3"), CController(exact_b3, "bartoszewicz3")
    own = CController(exact_b3, "bartoszewicz3", build_dir=tmp_path / "own")
    other = CController(exact_b3, "bartoszewicz3", extra_args=["-std=c99", "-O0"])
    assert a.lib is b.lib and own.lib is not a.lib and other.lib is not a.lib
    m = generator.exact_model("bartoszewicz3")
    q, qd, qdd = random_states(m.robot, 50, 5)
    for k in range(50):
        args = (q[k], qd[k], q[k] + 0.01, qd[k], qdd[k])
        assert np.array_equal(a.step(a.initial_state(), *args), own.step(own.initial_state(), *args))


@needs("gcc")
def test_builds_in_two_threads_from_a_relative_folder(exact_b3, monkeypatch):
    """verify's host build and its firmware checks' build run side by side: two threads building from a relative
    folder (cffi's compile moves the working directory) both get a controller that steps."""
    from firmware_sim import cbuild

    monkeypatch.chdir(exact_b3.parent)
    monkeypatch.setattr(cbuild, "_MODULES", {})  # both threads build (or wait for the other's build)
    got, errors = [], []

    def build():
        try:
            got.append(cbuild.CController("ctl", "bartoszewicz3"))
        except Exception as e:  # noqa: BLE001 - reported by the assertion below
            errors.append(e)

    threads = [threading.Thread(target=build) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(got) == 2
    z = np.zeros(3)
    assert np.array_equal(got[0].step(got[0].initial_state(), z, z, z, z, z), got[1].step(got[1].initial_state(), z, z, z, z, z))


def test_trajectory_sup_is_made_once_and_handed_out_as_copies():
    """Trajectory.sup keeps each order's bound: the kept one is the curve's own computation's (bit for bit, also
    after a caller wrote into what it got), for a Fourier and a quintic trajectory."""
    for name in ("puma560_default", "bartoszewicz3_default"):
        traj = generator.load_trajectory(name)
        for order in range(5):
            first = traj.sup(order)
            first[:] = -1.0
            curve = traj._curve
            fresh = curve.sup(order, traj.tf) if type(curve).__name__ == "_Fourier" else curve.sup(order)
            assert np.array_equal(traj.sup(order), fresh), (name, order)


def test_a_plant_with_an_actuation_is_never_compiled(monkeypatch):
    """The realistic loop's actuation (friction, ripple) stays on the CasADi machine: its operations are not among
    those compared above. A plain plant of the same model does start its compile."""
    monkeypatch.setattr(P, "COMPILE_AFTER", 1)
    m = generator.exact_model("bartoszewicz3")
    acted = P.Plant(m, actuation=lambda x, tau: 2.0 * tau)
    acted.advance(np.zeros(6), np.ones(3), 1e-3, 2)
    assert not acted.compiles and acted._advance[2]._thread is None
    monkeypatch.setattr(P, "_BUILT", type(P._BUILT)())
    plain = P.Plant(m)
    plain.advance(np.zeros(6), np.ones(3), 1e-3, 2)
    plain._advance[2]._thread.join()
    assert plain.compiles and plain._advance[2]._thread is not None


@needs("gcc")
def test_the_compile_survives_the_sanitizer_runtime(tmp_path):
    """verify's sanitized loop preloads libasan; CasADi's own file writer loads a plugin with RTLD_DEEPBIND, which
    that runtime aborts on. The compile writes its C itself: under the preload it still compiles, and the process
    exits 0 (verify also keeps that process's plant on the machine, ZETAGEN_PLANT_COMPILE=0)."""
    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    code = ("import numpy as np, generator\n"
            "from firmware_sim import plant as P\n"
            "p = P.Plant(generator.exact_model('bartoszewicz3'))\n"
            "p.advance(np.zeros(6), np.ones(3), 1e-3, 2)\n"
            "i = p._advance[2]\n"
            "i._compile()\n"
            "assert i._ready is not None\n")
    env = dict(os.environ, LD_PRELOAD=libasan, ASAN_OPTIONS="detect_leaks=0", PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
