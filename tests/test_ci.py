""".ci/run's skip gate (.ci/skips.py): a pytest run under xdist with any skipped test, a whole file's
included, fails CI and names it; a run without skips passes."""
import os
import subprocess
import sys

from conftest import ROOT

TESTS = {
    "test_a.py": "import pytest\n\ndef test_runs():\n    assert True\n\n@pytest.mark.skipif(True, reason='no tool')\n"
                 "def test_guarded():\n    pass\n\ndef test_skips_inside():\n    pytest.skip('inside')\n",
    "test_b.py": "import pytest\npytest.importorskip('no_such_module_zetagen')\n\ndef test_never():\n    pass\n",
    "test_c.py": "import pytest\n\n@pytest.mark.xfail(reason='known')\ndef test_xfails():\n    assert False\n",
}


def _gate(tmp_path, files: dict[str, str]) -> subprocess.CompletedProcess:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    junit = tmp_path / "junit.xml"
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}  # not CI's own report
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider", f"--junitxml={junit}",
                        str(tmp_path)], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stdout + r.stderr  # skips do not fail pytest itself: that is why the gate exists
    return subprocess.run([sys.executable, str(ROOT / ".ci" / "skips.py"), str(junit)], capture_output=True, text=True)


def test_any_skip_fails_the_gate_and_is_named(tmp_path):
    g = _gate(tmp_path, TESTS)
    assert g.returncode == 1, g.stdout + g.stderr
    for name in ("test_guarded", "test_skips_inside", "test_xfails", "test_b"):
        assert name in g.stderr, (name, g.stderr)
    assert "4 of 5 tests skipped" in g.stderr


def test_no_skip_passes_the_gate(tmp_path):
    g = _gate(tmp_path, {"test_a.py": "def test_one():\n    pass\n\ndef test_two():\n    pass\n"})
    assert g.returncode == 0 and "2 tests, none skipped" in g.stdout, g.stdout + g.stderr
