"""The peers benchmark's machinery (benchmarks/peers.py): the same law from CasADi and from zetagen, compiled."""
import sys

import numpy as np
import pytest
from conftest import ROOT, needs

import generator
from generator.control import make_gains
from generator.controller import cheapest_exact

sys.path.insert(0, str(ROOT / "benchmarks"))
import peers  # noqa: E402  (benchmarks/ is not a package: a rename must fail here, not skip)


@needs("gcc", "valgrind")
def test_casadi_and_zetagen_controllers_agree_and_are_counted(tmp_path, monkeypatch):
    """CasADi's generated law and zetagen's compile to the same torques; callgrind counts each step's instructions."""
    monkeypatch.chdir(tmp_path)
    m = generator.exact_model("bartoszewicz3")
    g = make_gains(3, dt=0.002)
    f = peers.casadi_law(m, g, cse=False)
    ops = peers.casadi_ops(f)
    assert ops["total"] > 1000 and ops["sin"] > 0  # the expanded Lagrange-Euler law
    exe_c, fn_c = peers.bench_casadi(f, 3, tmp_path / "casadi")
    law, built = cheapest_exact(m, g)
    assert law.coriolis == "christoffel"  # so both are the same law, term for term
    exe_z, fn_z = peers.bench_zetagen(law, "exact", 3, tmp_path / "zg", built)
    a, b = peers.run_outputs(exe_c, 500), peers.run_outputs(exe_z, 500)
    assert abs(a - b) <= 1e-10 * abs(a)
    ic, iz = peers.instructions(exe_c, fn_c, 50), peers.instructions(exe_z, fn_z, 50)
    # a step is hundreds of instructions at least, and the same count twice (callgrind is deterministic)
    assert 100 < iz < ic and peers.instructions(exe_z, fn_z, 50) == iz


def test_pinocchio_cross_check_is_tight():
    pytest.importorskip("pinocchio")  # peers.pinocchio_check imports it; only this test needs it
    m = generator.exact_model("bartoszewicz3")
    rel, us = peers.pinocchio_check(m, make_gains(3, dt=0.002), states=50)
    assert rel < 1e-12 and us > 0 and np.isfinite(us)
