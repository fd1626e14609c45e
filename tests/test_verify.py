"""`zetagen verify` and `zetagen demo` when a tool is missing: a check that did not run is named, never passed,
and fails the status unless --allow-missing names its tool; the target-instructions check can fail."""
import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT, VERIFY_TOOLS, needs

from generator.app import verify as V
from firmware_sim.firmware import CLOCKS_HZ


def zetagen(*args, path: str | None = None):
    env = dict(os.environ, COLUMNS="1000")  # argparse's help on one line: no hyphenated name broken across lines
    if path is not None:
        env["PATH"] = path
    return subprocess.run([sys.executable, "-m", "generator", *args], capture_output=True, text=True, cwd=ROOT, env=env)


def path_without(tmp_path, *hidden: str) -> str:
    """A PATH with every executable of the current one except `hidden`: each directory mirrored by symlinks,
    so what verify finds is exactly what a machine without those tools would give it."""
    dirs = []
    for k, d in enumerate(os.environ["PATH"].split(os.pathsep)):
        if not os.path.isdir(d):
            continue
        m = tmp_path / "path" / str(k)
        m.mkdir(parents=True)
        for f in os.listdir(d):
            if f not in hidden:
                (m / f).symlink_to(os.path.join(d, f))
        dirs.append(str(m))
    return os.pathsep.join(dirs)


@pytest.fixture(scope="module")
def robust(tmp_path_factory):
    d = tmp_path_factory.mktemp("robust")
    r = zetagen("generate", "bartoszewicz3", "--law", "robust", "--zeta", "2", "--dt", "0.003", "--out", str(d))
    assert r.returncode == 0, r.stderr
    return d


def _rows(stdout: str) -> dict[str, str]:
    """{check name: its verdict column} from verify's table."""
    rows = {}
    for line in stdout.splitlines():
        for verdict in ("not run", "pass", "FAIL"):
            if line.startswith(verdict + " "):
                rows[line[8:].split("  ")[0].strip()] = verdict
    return rows


@needs(*VERIFY_TOOLS)
def test_missing_tools_are_named_and_fail_the_status(robust, tmp_path):
    """Without clang and arm-none-eabi-gcc: the clang compile, the Cortex-M4 build and the no-allocator check are
    "not run" (listed, with how to install each), the status is 1 and "all checks passed" appears nowhere. With
    --allow-missing naming both the status is 0 and the summary still names all three as not checked; naming
    only one of the two leaves the status 1."""
    path = path_without(tmp_path, "clang", "arm-none-eabi-gcc")
    unrun = {"clang strict", "cortex-m4 build", "no allocator"}
    r = zetagen("verify", str(robust), path=path)
    rows = _rows(r.stdout)
    assert r.returncode == 1, r.stdout + r.stderr
    assert {k for k, v in rows.items() if v == "not run"} == unrun and set(rows.values()) == {"pass", "not run"}
    assert "all checks passed" not in r.stdout
    assert f"{len(rows) - 3} passed, 0 failed, 3 not run" in r.stdout
    assert "apt-get install clang" in r.stdout and "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi" in r.stdout
    assert "--allow-missing arm-none-eabi-gcc,clang" in r.stdout

    allowed = zetagen("verify", str(robust), "--allow-missing", "clang,arm-none-eabi-gcc", path=path)
    assert allowed.returncode == 0, allowed.stdout + allowed.stderr
    assert "all checks passed" not in allowed.stdout and "3 not run" in allowed.stdout
    lines = [line for line in allowed.stdout.splitlines() if "NOT CHECKED" in line]
    assert len(lines) == 2 and "clang strict" in lines[0] and "cortex-m4 build, no allocator" in lines[1]

    half = zetagen("verify", str(robust), "--allow-missing", "clang", "--json", path=path)
    data = json.loads(half.stdout)
    assert half.returncode == 1 and data["status"] == 1 and data["not_run"] == 3 and data["failed"] == 0
    outcomes = {c["name"]: (c["outcome"], c["missing"]) for c in data["checks"]}
    assert outcomes["clang strict"] == ("not run", "clang") and outcomes["no allocator"] == ("not run", "arm-none-eabi-gcc")
    assert outcomes["gcc strict"] == ("pass", None)


@needs(*VERIFY_TOOLS)
def test_with_every_tool_verify_passes_and_says_so(robust):
    r = zetagen("verify", str(robust), "--json")
    data = json.loads(r.stdout)
    assert r.returncode == 0 and data["status"] == 0 and data["not_run"] == 0 and data["failed"] == 0
    assert all(c["outcome"] == "pass" for c in data["checks"]) and data["passed"] == len(data["checks"]) >= 10


@pytest.mark.parametrize("value", ["cc", "clang,valgrind", "clang,", ""])
def test_an_unknown_allow_missing_name_exits_2(robust, value):
    for command in (["verify", str(robust)], ["demo", "--out", str(robust / "never")]):
        r = zetagen(*command, "--allow-missing", value)
        assert r.returncode == 2, r.stdout + r.stderr
        assert r.stderr.count("\n") == 1 and "--allow-missing" in r.stderr and "Traceback" not in r.stderr
        assert r.stdout == ""  # refused before anything ran
    assert not (robust / "never").exists()


def test_the_help_lists_exactly_the_names_allow_missing_accepts():
    for command in ("verify", "demo"):
        text = " ".join(zetagen(command, "--help").stdout.split())
        listed = text.split("TOOL is one of ")[1].split(";")[0].split(", ")
        assert listed == list(V.TOOLS), command


@needs("gcc")
def test_fixed_point_symbol_checks_are_not_run_without_the_cross_compiler(tmp_path, monkeypatch):
    """The no-allocator and no-floating-point checks read the Cortex-M object: without arm-none-eabi-gcc they
    are in the list as not run (they used to vanish), with the tool to install."""
    d = tmp_path / "q"
    r = zetagen("generate", "bartoszewicz3", "--law", "exact", "--scalar", "q", "--dt", "0.002", "--out", str(d))
    assert r.returncode == 0, r.stderr
    real = V.shutil.which
    monkeypatch.setattr(V.shutil, "which", lambda name, *a, **k: None if name == "arm-none-eabi-gcc" else real(name, *a, **k))
    checks = {c.name: c for c in V.check_compilers(d, "bartoszewicz3", "q")}
    for name in ("cortex-m3 build", "no allocator", "no floating point"):
        assert checks[name].outcome == "not run" and checks[name].missing == "arm-none-eabi-gcc", checks[name]
        assert "apt-get install gcc-arm-none-eabi" in checks[name].detail
    text, status = V.summary(list(checks.values()))
    assert status == 1 and "cortex-m3 build, no allocator, no floating point" in text
    assert V.summary(list(checks.values()), ("arm-none-eabi-gcc",))[1] == 0


@needs(*VERIFY_TOOLS)
def test_a_workspace_model_without_a_trajectory_is_not_closed_loop_checked(tmp_path):
    """A workspace model of a robot file (no shipped trajectory): the sampled-data and closed-loop checks are not
    run for want of a trajectory, which fails the status unless --allow-missing names "trajectory"."""
    from conftest import PRISMATIC_ROBOT

    (tmp_path / "rp.toml").write_text(PRISMATIC_ROBOT)
    d = tmp_path / "rp"
    r = zetagen("generate", str(tmp_path / "rp.toml"), "--law", "robust", "--zeta", "3", "--workspace", "--dt", "0.002",
                "--out", str(d))
    assert r.returncode == 0, r.stderr
    checks = V.verify(d)
    by = {c.name: c for c in checks}
    assert by["sampled loop"].missing == by["closed loop"].missing == "trajectory"
    assert {c.name for c in checks if c.passed is not True} == {"sampled loop", "closed loop"}
    assert "500 steps" in by["sanitizers"].detail  # what ran under the sanitizers, not a closed loop
    text, status = V.summary(checks)
    assert status == 1 and "not run: sampled loop, closed loop: no trajectory" in text
    text, status = V.summary(checks, ("trajectory",))
    assert status == 0 and "NOT CHECKED" in text and "all checks passed" not in text


def test_summary_counts_and_status():
    """Three outcomes, counted apart; a failure is status 1 whatever is allowed; "all checks passed" only when
    every check ran and passed."""
    ok, bad = V.Check("a", True, ""), V.Check("b", False, "")
    skipped = V.not_run("c", "clang")
    assert V.summary([ok]) == ("verify: 1 passed, 0 failed, 0 not run: all checks passed", 0)
    text, status = V.summary([ok, bad, skipped], ("clang",))
    assert status == 1 and text.startswith("verify: 1 passed, 1 failed, 1 not run") and "FAILED: b" in text
    text, status = V.summary([ok, skipped], ("clang",))
    assert status == 0 and "all checks passed" not in text and "NOT CHECKED (allowed by --allow-missing): c" in text
    with pytest.raises(ValueError):
        V.Check("d", None, "no reason")  # not run without what was missing
    with pytest.raises(ValueError):
        V.Check("e", True, "", "clang")


def _report(scalar: str, **ops) -> dict:
    if scalar == "q":
        return {"scalar": "q", "fixed": {"ops": {k: ops.get(k, 0) for k in ("add", "mul", "shift", "sat", "cmp", "lut")}}}
    return {"scalar": scalar, "ops": {k: ops.get(k, 0) for k in ("add", "mul", "div", "sqrt", "sin", "cos")}}


def test_target_instructions_check_fails_outside_its_bounds():
    """check_instructions against hand numbers. At T_s = 1 ms the budget is 168000 instructions on the M4F
    (168 MHz, at most one instruction per cycle) and 72000 on the M3 (72 MHz). Below: half of
    mul + div + sqrt + sin + cos = (60 + 3 + 1 + 2 + 2) / 2 = 34 (the 1000 additions do not count); for fixed
    point half of mul + lut = (40 + 4) / 2 = 22."""
    rep, dt = _report("float", add=1000, mul=60, div=3, sqrt=1, sin=2, cos=2), 1e-3
    assert dt * CLOCKS_HZ["cortex-m4"] == 168000 and dt * CLOCKS_HZ["cortex-m3"] == 72000
    m4 = "cortex-m4"
    assert V.check_instructions([34, 500, 168000], 3, rep, dt, m4).passed is True
    assert V.check_instructions([33, 500, 600], 3, rep, dt, m4).passed is False  # fewer than the step's operations need
    assert V.check_instructions([500, 500, 168001], 3, rep, dt, m4).passed is False  # cannot meet T_s on the part
    assert V.check_instructions([500, 500], 3, rep, dt, m4).passed is False  # a step missing from the trace
    # the M3's slower clock: a step the M4F meets does not fit an M3's period
    assert V.check_instructions([500, 500, 72000], 3, rep, dt, "cortex-m3").passed is True
    slow = V.check_instructions([500, 500, 72001], 3, rep, dt, "cortex-m3")
    assert slow.passed is False and "72 MHz" in slow.detail
    q = _report("q", add=500, mul=40, shift=300, lut=4)
    assert V.check_instructions([22, 22, 22], 3, q, dt, m4).passed is True
    assert V.check_instructions([21, 22, 22], 3, q, dt, m4).passed is False


@needs(*VERIFY_TOOLS)
def test_demo_without_the_cross_compiler_says_what_it_could_not_check(tmp_path):
    """The demo on a machine without arm-none-eabi-gcc: it names the checks it could not run and the packages to
    install, does not say "all checks passed", exits 1 (0 with --allow-missing arm-none-eabi-gcc), and its
    summary.json carries the three outcomes."""
    path = path_without(tmp_path, "arm-none-eabi-gcc")
    r = zetagen("demo", "--out", str(tmp_path / "demo"), path=path)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "all checks passed" not in r.stdout
    assert "not run: cortex-m4 build, no allocator: no arm-none-eabi-gcc; install it: apt-get install gcc-arm-none-eabi " \
           "libnewlib-arm-none-eabi" in r.stdout
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["status"] == 1 and summary["checks"]["no allocator"]["outcome"] == "not run"
    assert summary["checks"]["torques"]["outcome"] == "pass"
    allowed = zetagen("demo", "--out", str(tmp_path / "demo2"), "--allow-missing", "arm-none-eabi-gcc", path=path)
    assert allowed.returncode == 0 and "NOT CHECKED" in allowed.stdout and "all checks passed" not in allowed.stdout
