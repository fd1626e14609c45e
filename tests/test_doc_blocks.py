"""The docs' shell and Python blocks run as written (issue 22 items 2 and 3), and their measured times are stated.

benchmarks/doc_blocks.py finds every ```sh and ```python block of README.md and docs/*.md and runs it in a fresh
folder; here the suite runs the commands that runner measured at under 15 s (its fast set, read from
generator/runtimes.json, never guessed) and checks each exits 0. The long ones run only by
`python benchmarks/doc_blocks.py` (docs/cli.md says how long each took). README.md's Python block is run by
tests/test_readme.py (which also checks it writes nothing), so it is not run a second time here.
"""
from __future__ import annotations

import json
import sys

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import doc_blocks  # noqa: E402
from docgen import read_block  # noqa: E402

from generator.app import runtimes  # noqa: E402
from generator.cli import main  # noqa: E402

BLOCKS = doc_blocks.blocks()
DATA = doc_blocks.load_data()


def _groups() -> list[tuple[doc_blocks.Block, list[doc_blocks.Command]]]:
    """The fast commands, each with the earlier ones it reads the output of, as separate items: xdist spreads them
    over both workers, while each item still runs its commands in order in one fresh folder."""
    out = []
    for b, cs in doc_blocks.fast_commands(DATA):
        cs = [c for c in cs if not (c.lang == "python" and c.page == "README.md")]
        required = {id(p) for c in cs for p in doc_blocks.needs(b, c)}
        out += [(b, doc_blocks.needs(b, c) + [c]) for c in cs if id(c) not in required]
    return out


FAST = _groups()
IDS = [f"{b.name}#{b.commands.index(cs[-1]) + 1}" for b, cs in FAST]


def test_the_runner_finds_the_docs_blocks_and_names_what_it_does_not_run():
    names = {b.name.split(":")[0] for b in BLOCKS}
    assert {"README.md", "docs/mujoco.md", "docs/trajectory-format.md", "docs/simplify.md"} <= names
    using = next(b for b in BLOCKS if any(c.key == "zetagen models" for c in b.commands))
    assert [c.key for c in using.commands][-1].startswith("zetagen generate panda")  # one command a line, in order
    print("\nnot run by tests/test_doc_blocks.py nor benchmarks/doc_blocks.py:")
    for (page, command), why in doc_blocks.EXCLUDED.items():
        print(f"  {page}: {command}  -- {why}")
    documented = {(c.page, c.key) for b in BLOCKS for c in b.commands}
    assert set(doc_blocks.EXCLUDED) <= documented, "an exclusion names a command the docs no longer have"
    assert len(doc_blocks.EXCLUDED) <= 2


def test_the_docs_name_no_placeholder_files():
    """Every file a command reads exists in docs/examples/ or is written by an earlier command of its block."""
    for b in BLOCKS:
        for c in b.commands:
            for word in c.key.split():
                if word.startswith("docs/examples/"):
                    assert (ROOT / word).is_file(), f"{b.name}: {word} is not shipped"
            for placeholder in ("my_arm.toml", "my_motion.csv", "my_gains.toml", "my.csv", " DIR"):
                assert placeholder not in c.key, f"{b.name}: {c.label} names the placeholder {placeholder.strip()}"


def test_the_needs_of_a_command_are_the_commands_that_wrote_its_folder():
    using = next(b for b in BLOCKS if any(c.key == "zetagen models" for c in b.commands))
    verify = next(c for c in using.commands if c.key == "zetagen verify ctl-b3/")
    assert [c.key for c in doc_blocks.needs(using, verify)] == ["zetagen generate bartoszewicz3 --law robust --zeta 2 "
                                                                 "--dt 0.003 --out ctl-b3/"]


def test_the_measured_table_is_current_and_says_which_rows_were_not_measured():
    """docs/cli.md's block is what the runner writes from generator/runtimes.json, and no row outlives its command."""
    stale = "run `python benchmarks/doc_blocks.py --table` (or measure the changed commands with --only)"
    assert read_block("cli.md", "runtimes") == doc_blocks.table(DATA), stale
    keys = {c.key for b in BLOCKS for c in b.commands}
    assert set(DATA["commands"]) <= keys, "generator/runtimes.json has rows for commands the docs no longer have: " + stale
    unmeasured = [c for b in BLOCKS for c in b.commands if c.key not in DATA["commands"] and not doc_blocks.excluded(c)]
    assert read_block("cli.md", "runtimes").count("| not measured |") == len(unmeasured)
    # an edited command loses its row, and so would leave the suite's fast set unseen: only the listed ones may
    assert {c.key for c in unmeasured} == set(doc_blocks.NOT_MEASURED), "measure: python benchmarks/doc_blocks.py --only ..."


@pytest.mark.parametrize("block,commands", FAST, ids=IDS)
def test_the_fast_commands_of_a_doc_block_run_as_written(block, commands):
    # a timeout of 5x the measured time (at least 60 s): a loaded CI machine is slower, a hung command is not
    longest = max(DATA["commands"][c.key]["seconds"] for c in commands)
    for c, status, seconds, tail, _ in doc_blocks.run_block(block, commands, timeout=max(60.0, 5 * longest), log=lambda s: None):
        assert status == "pass", f"{block.name}: {c.label}: {status} after {seconds:.0f} s\n{tail}"


def test_the_suite_runs_the_fast_set_within_its_budget():
    # the brief's budget: under ~2 min of the suite on 2 loaded cores, as measured by the runner
    assert sum(DATA["commands"][c.key]["seconds"] for _, cs in FAST for c in cs) < 120
    assert {c.key for _, cs in FAST for c in cs} >= {"zetagen models", "zetagen verify ctl-b3/"}


TABLE = {"commands": {
    "zetagen paper --out docs/paper --doc docs/paper-reproduction.md":
        {"seconds": 1500.0, "status": "pass", "commit": "abc1234", "nproc": 2, "cpu": "X", "load": 2.5},
    "zetagen models": {"seconds": 1.3, "status": "pass", "commit": "abc1234", "nproc": 2, "cpu": "X", "load": 2.5},
    "zetagen ops puma560 --zeta-sweep --dt 0.002":
        {"seconds": 400.0, "status": "fail", "commit": "abc1234", "nproc": 2, "cpu": "X", "load": 2.5},
}}


def test_a_long_command_as_measured_gets_its_estimate_and_nothing_else_does():
    line = runtimes.estimate(["paper", "--out", "elsewhere", "--doc", "r.md"], TABLE)  # output paths do not matter
    assert line == ("zetagen: paper takes about 25 min on 2 cores (X, load 2.5; measured by benchmarks/doc_blocks.py "
                    "at abc1234)")
    assert runtimes.estimate(["paper", "--out=elsewhere", "--doc", "r.md"], TABLE) == line
    assert runtimes.estimate(["paper", "--t-final", "5", "--out", "x", "--doc", "r.md"], TABLE) is None  # other work
    assert runtimes.estimate(["models"], TABLE) is None                      # fast
    assert runtimes.estimate(["ops", "puma560", "--zeta-sweep", "--dt", "0.002"], TABLE) is None  # did not pass
    assert runtimes.estimate(["verify", "ctl/"], {"commands": {"zetagen verify ctl/": TABLE["commands"]["zetagen paper "
                             "--out docs/paper --doc docs/paper-reproduction.md"]}}) is None  # DIR decides


def test_the_command_line_prints_the_estimate_on_stderr_before_it_runs(monkeypatch, capsys):
    """The estimate comes when the command's first long step starts (here the workspace Gram matrix), so a command
    that stops on bad input before any work still prints its one error line and nothing else."""
    slow = dict(TABLE["commands"]["zetagen models"], seconds=95.0)
    table = {"commands": {"zetagen simplify planar2 --zeta 1 --workspace": slow,
                          "zetagen simplify planar2 --zeta 99 --workspace": slow}}
    monkeypatch.setattr(runtimes, "measured", lambda: table)
    assert main(["simplify", "planar2", "--zeta", "1", "--workspace"]) == 0
    out = capsys.readouterr()
    assert out.err.startswith("zetagen: simplify planar2 takes about 1.6 min on 2 cores") and "zetagen:" not in out.out
    assert main(["simplify", "planar2", "--zeta", "99", "--workspace"]) == 2  # p = 5 for planar2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("zetagen: error:") and "takes about" not in err, err


def test_the_packaged_data_is_what_the_cli_reads():
    assert runtimes.measured() == json.loads((ROOT / "generator" / "runtimes.json").read_text(encoding="utf-8"))
