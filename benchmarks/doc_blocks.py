"""Run every ```sh and ```python block of README.md and docs/*.md, and record how long each command takes.

    python benchmarks/doc_blocks.py                      # every block; writes the table and the data file
    python benchmarks/doc_blocks.py --only 'paper|pareto'  # just the commands matching the pattern (and what they need)
    python benchmarks/doc_blocks.py --list               # the commands, their measured times and the fast set
    python benchmarks/doc_blocks.py --table              # run nothing; rewrite the table (after the docs changed)

Each block runs in a fresh temporary folder holding a copy of docs/examples/ (the docs' commands are written
from a clone's root, so `docs/examples/panda_gains.toml` resolves), with a `zetagen` on PATH that runs this
checkout (`python -m generator`, PYTHONPATH = the checkout). A shell block's lines run in order in that one
folder, so `zetagen verify ctl-b3/` finds what the `generate` above it wrote; a Python block is one command, run
by a fresh interpreter. A command passes when it exits 0 within the timeout.

The docs name no placeholder files: where a command needs an input of the reader's own (a URDF, a gains file,
a motion) it names a file shipped in docs/examples/ instead, so every command runs as written. Nothing is
skipped silently: a block or command the runner cannot run is either a failure or listed in EXCLUDED with its
reason, and tests/test_doc_blocks.py prints that list.

What it writes: the measured wall time of each command into generator/runtimes.json (package data, read by
`zetagen` to print an estimate before a long command, generator/app/runtimes.py) and into the generated block
`runtimes` of docs/cli.md. `--only` merges into both: rows not run keep their earlier measurement, or say
"not measured" if there never was one; rows whose command left the docs are dropped. Machine, load and commit
are recorded with every row (a row measured at another commit keeps its own).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docgen import write_blocks  # noqa: E402

DATA = ROOT / "generator" / "runtimes.json"
PAGES = ["README.md"] + sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md"))
sys.path.insert(0, str(ROOT))
from generator.app.runtimes import LONG_SECONDS as FAST_SECONDS  # noqa: E402  below it: in the suite; at or above: an estimate

# (page, command as written): why the runner does not run it. Printed by tests/test_doc_blocks.py.
EXCLUDED = {
    ("README.md", "python3 -m pip install . && zetagen demo"):
        "installs the package into the running Python (the runner must not); the demo is run by "
        "tests/test_cli.py::test_demo_runs_the_whole_job",
    ("README.md", "python3 -m pip install '.[test]' && python3 -m pytest -q"):
        "installs the package and runs the whole suite: run by CI itself (.ci/run runs this line)",
}

# Commands documented but not measured yet (their table rows say so), each with why. Any other command without a
# measurement fails tests/test_doc_blocks.py: an edited command loses its row and must be measured again.
NOT_MEASURED: dict[str, str] = {}


@dataclass
class Command:
    page: str
    line: int            # 1-based line of the page the command starts on
    lang: str            # "sh" or "python"
    text: str            # as written (a shell line with its comment, or a whole Python block)
    ordinal: int = 0     # for a Python block: which of its page's Python blocks (1, 2, ...), a name that line edits keep

    @property
    def key(self) -> str:
        """What identifies the command across edits of the page around it: the command itself, comment dropped."""
        if self.lang == "python":
            return self.text
        return _strip_comment(self.text)

    @property
    def label(self) -> str:
        return self.key if self.lang == "sh" else f"Python block {self.ordinal} ({self.text.count(chr(10))} lines)"


@dataclass
class Block:
    page: str
    line: int
    lang: str
    commands: list[Command] = field(default_factory=list)

    @property
    def name(self) -> str:
        return f"{self.page}:{self.line}"


def _strip_comment(line: str) -> str:
    """A shell line without its trailing `# comment` (shlex knows what is quoted)."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=True)
    lex.whitespace_split = True
    lex.commenters = ""
    out = []
    for tok in lex:
        if tok.startswith("#"):
            break
        out.append(shlex.quote(tok) if not re.fullmatch(r"[&|;<>()]+", tok) else tok)
    return " ".join(out)


def blocks(root: Path = ROOT) -> list[Block]:
    """Every ```sh and ```python block of the pages, with its commands in order."""
    found = []
    for page in PAGES:
        lines = (root / page).read_text(encoding="utf-8").splitlines()
        i, python = 0, 0
        while i < len(lines):
            m = re.fullmatch(r"```(sh|python)\s*", lines[i])
            if not m:
                i += 1
                continue
            lang, start, body = m.group(1), i + 1, []
            i += 1
            while i < len(lines) and lines[i] != "```":
                body.append(lines[i])
                i += 1
            i += 1
            b = Block(page, start, lang)
            if lang == "python":
                python += 1
                b.commands.append(Command(page, start + 1, lang, "\n".join(body) + "\n", python))
            else:
                pending, first = "", 0
                for k, text in enumerate(body):
                    if not pending and (not text.strip() or text.lstrip().startswith("#")):
                        continue
                    first = first or start + 1 + k
                    if text.endswith("\\"):
                        pending += text[:-1] + " "
                        continue
                    b.commands.append(Command(page, first, lang, (pending + text).strip()))
                    pending, first = "", 0
            found.append(b)
    return found


def excluded(c: Command) -> str | None:
    return EXCLUDED.get((c.page, c.key))


def _outputs(c: Command) -> set[str]:
    """The folders a shell command writes (`--out DIR`), which later commands of its block may read."""
    words = shlex.split(c.key) if c.lang == "sh" else []
    return {w.rstrip("/") for a, w in zip(words, words[1:]) if a == "--out"}


def needs(block: Block, c: Command) -> list[Command]:
    """The earlier commands of the block whose outputs c names (verify DIR after generate --out DIR)."""
    words = {w.rstrip("/") for w in shlex.split(c.key)} if c.lang == "sh" else set()
    out = []
    for earlier in block.commands[:block.commands.index(c)]:
        if _outputs(earlier) & words and earlier is not c:
            out.extend(x for x in needs(block, earlier) + [earlier] if x not in out)
    return out


def load_data() -> dict:
    return json.loads(DATA.read_text(encoding="utf-8")) if DATA.exists() else {"commands": {}}


def fast_commands(data: dict | None = None) -> list[tuple[Block, list[Command]]]:
    """Per block, the commands measured to pass in under FAST_SECONDS whose prerequisites are fast too.

    Derived from the measured table, never guessed: a command without a measurement is not fast."""
    data = load_data() if data is None else data
    rows = data["commands"]
    out = []
    for b in blocks():
        fast: list[Command] = []
        for c in b.commands:
            row = rows.get(c.key)
            if excluded(c) or row is None or row["status"] != "pass" or row["seconds"] >= FAST_SECONDS:
                continue
            if all(p in fast for p in needs(b, c)):
                fast.append(c)
        if fast:
            out.append((b, fast))
    return out


def _shim(folder: Path) -> Path:
    """A folder with a `zetagen` that runs this checkout, to put first on PATH."""
    bin_dir = folder / "bin"
    bin_dir.mkdir()
    exe = bin_dir / "zetagen"
    exe.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m generator "$@"\n', encoding="utf-8")
    exe.chmod(0o755)
    return bin_dir


def environment(shim: Path, cache: str | None = None) -> dict[str, str]:
    env = dict(os.environ)
    if cache is not None:
        env["ZETAGEN_CACHE_DIR"] = cache
    env["PATH"] = f"{shim}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    return env


def workdir(parent: Path) -> Path:
    """A fresh folder laid out as a clone's root as far as the docs' commands read it: docs/examples/."""
    wd = Path(tempfile.mkdtemp(prefix="block-", dir=parent))
    shutil.copytree(ROOT / "docs" / "examples", wd / "docs" / "examples")
    return wd


def run_command(c: Command, cwd: Path, env: dict[str, str], timeout: float) -> tuple[str, float, str]:
    """Run c in cwd: ("pass" | "fail" | "timeout", wall seconds, the output's tail)."""
    argv = ["bash", "-e", "-o", "pipefail", "-c", c.text] if c.lang == "sh" else [sys.executable, "-c", c.text]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        return "timeout", time.perf_counter() - t0, out[-2000:]
    seconds = time.perf_counter() - t0
    tail = (r.stdout[-1500:] + r.stderr[-2500:]).strip()
    return ("pass" if r.returncode == 0 else "fail"), seconds, f"exit {r.returncode}\n{tail}"


def run_block(b: Block, commands: list[Command], timeout: float, log=print,
              cache: str | None = None) -> list[tuple[Command, str, float, str, float]]:
    """The commands (in block order) in one fresh folder; each is run even when an earlier one failed.

    Each result: (command, status, wall seconds, output's tail, 1-minute load average when it started)."""
    results = []
    with tempfile.TemporaryDirectory(prefix="zetagen-docs-") as tmp:
        env = environment(_shim(Path(tmp)), cache)
        wd = workdir(Path(tmp))
        for c in commands:
            log(f"[{b.name}] {c.label}")
            load = os.getloadavg()[0]
            status, seconds, tail = run_command(c, wd, env, timeout)
            log(f"    {status} in {seconds:.1f} s (load {load:.1f})" + ("" if status == "pass" else "\n" + tail))
            results.append((c, status, seconds, tail, load))
    return results


def machine() -> dict:
    model = ""
    try:
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        model = platform.processor()
    return {"nproc": os.cpu_count(), "cpu": model}


def commit() -> str:
    r = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    return (r.stdout.strip() or "unknown") + ("+changes" if dirty else "")


def duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s" if seconds < 10 else f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min"


def table(data: dict) -> str:
    """docs/cli.md's generated block: every documented command, its measured time or "not measured"."""
    rows = data["commands"]
    lines = ["| # | command | page | wall time | outcome | measured on |", "|---|---|---|---|---|---|"]
    n = 0
    for b in blocks():
        for c in b.commands:
            n += 1
            label = f"`{c.key}`" if c.lang == "sh" else f"{c.label}"
            label = label.replace("|", "\\|")
            why = excluded(c)
            row = rows.get(c.key)
            if why:
                when, outcome, where = "not run", why.replace("|", "\\|"), ""
            elif row is None:
                when, outcome, where = "not measured", NOT_MEASURED.get(c.key, "").replace("|", "\\|"), ""
            else:
                when = ("over " if row["status"] == "timeout" else "") + duration(row["seconds"])
                outcome = {"pass": "exit 0", "fail": "FAILED", "timeout": "timed out"}[row["status"]]
                where = f"{row['nproc']} cores, load {row['load']:.1f}, at {row['commit']}"
            lines.append(f"| {n} | {label} | {c.page} | {when} | {outcome} | {where} |")
    m = data.get("machine", machine())
    head = (f"Measured by `python benchmarks/doc_blocks.py` on {m['nproc']} cores ({m['cpu']}); \"load\" is the "
            "1-minute load average when the command started (other work shared the machine). A command below "
            f"{FAST_SECONDS:.0f} s runs in the suite (tests/test_doc_blocks.py); the others only by that script.\n")
    return head + "\n" + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="a regular expression: run only the commands whose text matches (and what they need)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per command (default 3600)")
    ap.add_argument("--cache", help="ZETAGEN_CACHE_DIR for the commands (default: a new empty one for the whole run, "
                    "as a new user's first pass through the docs has; later blocks find what earlier ones cached)")
    ap.add_argument("--list", action="store_true", help="list the commands and their measured times; run nothing")
    ap.add_argument("--table", action="store_true", help="run nothing: rewrite docs/cli.md's table and the data file "
                    "from the data file (after a doc edit moved or removed commands)")
    ap.add_argument("--no-write", action="store_true", help="run and report, but write neither the table nor the data")
    a = ap.parse_args(argv)
    data = load_data()
    if a.list:
        fast = {c.key for _, cs in fast_commands(data) for c in cs}
        for b in blocks():
            for c in b.commands:
                row = data["commands"].get(c.key)
                state = excluded(c) or ("not measured" if row is None else f"{row['status']} {duration(row['seconds'])}")
                print(f"{b.name:<28} {'fast' if c.key in fast else '    '}  {state:<14} {c.label}")
        return 0
    pattern = re.compile(a.only) if a.only else None
    failed = 0
    here = commit()
    cache = a.cache or tempfile.mkdtemp(prefix="zetagen-docs-cache-")
    for b in blocks():
        chosen = [c for c in b.commands if not excluded(c) and not a.table and (pattern is None or pattern.search(c.text))]
        if not chosen:
            continue
        todo = [c for c in b.commands if c in chosen or any(c in needs(b, x) for x in chosen)]
        for c, status, seconds, _, load in run_block(b, todo, a.timeout, cache=cache):
            failed += status != "pass"
            data["commands"][c.key] = {"seconds": round(seconds, 2), "status": status, "page": c.page,
                                       "commit": here, "load": round(load, 2),
                                       **machine()}
    keys = {c.key for b in blocks() for c in b.commands}
    data["commands"] = {k: v for k, v in sorted(data["commands"].items()) if k in keys}
    data["machine"] = machine()
    data["measured_by"] = "benchmarks/doc_blocks.py"
    if not a.no_write:
        DATA.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        write_blocks("cli.md", {"runtimes": table(data)})
        print(f"wrote {DATA.relative_to(ROOT)} and docs/cli.md's runtimes table")
    if not a.cache:
        shutil.rmtree(cache, ignore_errors=True)
    print(f"{failed} command(s) failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
