"""The README's Python blocks run as written (issue 22: a stale snippet fails here, not for a user).

Each ```python block of README.md is run in a fresh interpreter from an empty folder (so it relies on nothing
the repository's working directory would lend it), with the suite's cache folder; a NameError, an API that
moved or an assertion of the block's own fails it. The shell blocks (and docs/*.md's blocks) are run by
benchmarks/doc_blocks.py, their fast commands by tests/test_doc_blocks.py."""
import re
import subprocess
import sys

import pytest
from conftest import ROOT

BLOCKS = re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S | re.M)


def test_the_readme_has_python_blocks():
    assert BLOCKS, "README.md lost its Python example"


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_a_readme_python_block_runs_as_written(index, tmp_path):
    r = subprocess.run([sys.executable, "-c", BLOCKS[index]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    assert not list(tmp_path.iterdir()), "the block wrote into the folder it ran in"
