"""Progress of the long steps (generator.progress, the CLI's reporters) and interruptions that leave nothing behind
(generator.outputs' staging, the CLI's SIGTERM handler), on small cases: the 3-joint arm, short runs."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from generator import progress  # noqa: E402
from generator.outputs import clear_stale, staged  # noqa: E402

# the bar's own characters (rich's default bar and its columns); none may reach a non-terminal stderr
BAR = ("━", "ETA", "\x1b[")


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT))


def _zetagen(args: list[str], cwd: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "generator", *args], cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=300, **kw)


def _listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


KILLED = {
    # paper stages its folder (paper.py `reproduce`) before the minutes of runs; 0.5 s runs keep it short
    "paper": ["paper", "--t-final", "0.5", "--out", "x"],
    # generate stages --out from the start of the build (app/generate.py)
    "generate": ["generate", "bartoszewicz3", "--law", "robust", "--budget", "1%", "--dt", "0.002", "--out", "x"],
}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("command", sorted(KILLED))
def test_a_command_killed_mid_run_leaves_nothing_behind(tmp_path, command, sig):
    """Ctrl-C (SIGINT) or a timeout's SIGTERM while the command works in its staging folder: status 128 + the
    signal's number, one line saying so, no traceback, and nothing left in the folder (no staging folder, no
    temporary file, no --out)."""
    p = subprocess.Popen([sys.executable, "-m", "generator", *KILLED[command]], cwd=tmp_path, env=_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".x.zetagen-*")) and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert list(tmp_path.glob(".x.zetagen-*")), f"{command} never started its staging folder: {p.communicate()}"
        # again if it still runs 15 s later: a signal that lands inside a CasADi call can be swallowed by it
        # (tests/test_outputs.py's demo test), and a user would press Ctrl-C again
        while True:
            p.send_signal(sig)
            try:
                out, err = p.communicate(timeout=15)
                break
            except subprocess.TimeoutExpired:
                assert time.monotonic() < deadline + 120, f"{command} did not stop on {sig.name}"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 128 + sig, (p.returncode, out, err)
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert err.strip().splitlines()[-1].startswith(f"zetagen: {word}") and "Traceback" not in err, err
    assert _listing(tmp_path) == []


def test_a_stale_staging_folder_is_removed_by_the_next_run(tmp_path):
    """What a SIGKILLed run left beside --out (its staging folder and temporary file, named with its process id)
    goes at the next run into the same --out, one line each; a staging folder of a process still running stays
    (a second run into the same folder is not sabotaged)."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a process id that no longer runs
    stale = tmp_path / f".y.zetagen-{dead.pid}-abcd1234"
    (stale / "sub").mkdir(parents=True)
    (stale / "sub" / "half.c").write_text("/* half")
    legacy = tmp_path / ".y.zetagen-k3j_2x9q"  # zetagen's names before they carried the process id
    legacy.mkdir()
    tmpfile = tmp_path / f".y.zetagen-{dead.pid}-zz000000.tmp"
    tmpfile.write_text("half")
    live = tmp_path / f".y.zetagen-{os.getpid()}-live0000"  # this test's own process: running
    live.mkdir()
    other = tmp_path / f".yy.zetagen-{dead.pid}-abcd1234"  # another output's: not this run's business
    other.mkdir()
    mine = tmp_path / ".y.old-notes"  # a name tempfile would not give: the user's
    mine.mkdir()
    r = _zetagen(["generate", "bartoszewicz3", "--law", "robust", "--zeta", "3", "--dt", "0.002", "--out", "y"], tmp_path)
    assert r.returncode == 0, r.stderr
    notes = [line for line in r.stderr.splitlines() if line.startswith("zetagen: removed")]
    assert len(notes) == 3 and all("left by an interrupted run" in n for n in notes), r.stderr
    assert not stale.exists() and not legacy.exists() and not tmpfile.exists()
    assert live.is_dir() and other.is_dir() and mine.is_dir()
    assert (tmp_path / "y" / "bartoszewicz3.c").is_file()


def test_an_old_folder_a_killed_replace_set_aside_comes_back(tmp_path):
    """A replace (paper's `staged(replace=True)`) moves the old folder aside, then the new one in: killed between
    the two, the old folder is in `.NAME.old-PID-*/d` and NAME is missing; the next run puts it back first."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    aside = tmp_path / f".out.old-{dead.pid}-q1w2e3r4" / "d"
    aside.mkdir(parents=True)
    (aside / "summary.json").write_text("{}")
    lines = []
    clear_stale(tmp_path / "out", note=lines.append)
    assert (tmp_path / "out" / "summary.json").read_text() == "{}"
    assert _listing(tmp_path) == ["out", "out/summary.json"] and len(lines) == 2, lines


def _ops_json(tmp_path, *extra):
    return _zetagen(["ops", "bartoszewicz3", "--zeta-sweep", "--zetas", "1,2,3", "--dt", "0.002", "--json", *extra], tmp_path)


def test_json_progress_events_are_paired_and_count_up_to_their_totals(tmp_path):
    """With --json, stderr is one JSON object per event: every start has its end (nested, last started first
    ended), a task's `done` rises by one per advance to its total, and stdout is still the command's JSON result."""
    r = _ops_json(tmp_path)
    assert r.returncode == 0, r.stderr
    events = [json.loads(line) for line in r.stderr.splitlines()]
    assert events and all(set(e) >= {"event", "task", "done", "total"} for e in events)
    open_, seen = [], {}
    for e in events:
        if e["event"] == "start":
            assert e["done"] == 0
            open_.append(e["task"])
            seen[e["task"]] = 0
        elif e["event"] == "advance":
            assert open_ and open_[-1] == e["task"], (open_, e)
            assert e["done"] == seen[e["task"]] + 1 and (e["total"] is None or e["done"] <= e["total"]), e
            seen[e["task"]] = e["done"]
        else:
            assert e["event"] == "end" and open_.pop() == e["task"] and e["done"] == seen[e["task"]], e
            assert e["total"] is None or e["done"] == e["total"], e
            assert "ok" not in e
    assert open_ == []
    sweep = [e for e in events if e["task"].startswith("ζ sweep: lowering") and e["event"] == "end"]
    assert sweep and sweep[0]["done"] == 3 == sweep[0]["total"]  # one per ζ asked for
    result = json.loads(r.stdout)
    assert [row["zeta"] for row in result["rows"]] == [1, 2, 3]
    q = _ops_json(tmp_path, "--quiet")  # --quiet: no events, the same result
    assert q.returncode == 0 and q.stderr == "" and q.stdout == r.stdout


def test_off_a_terminal_the_output_is_what_it_was(tmp_path):
    """stderr not a terminal (a pipe, as in CI or a log): no bar, no event, stdout the library's own text
    (`report.simplify_text`, in this process with no reporter: an independent path); --quiet the same."""
    from generator.model import exact_model
    from generator.report import simplify_text
    from generator.simplify import simplify

    m = exact_model("bartoszewicz3")
    expected = simplify_text(simplify(m, 3, workspace=True), None, None, None, 0.0)
    for extra in ([], ["--quiet"]):
        r = _zetagen(["simplify", "bartoszewicz3", "--zeta", "3", "--workspace", *extra], tmp_path)
        assert r.returncode == 0 and r.stderr == "", r.stderr
        assert r.stdout == expected
        assert not any(c in r.stdout for c in BAR)


def test_on_a_terminal_a_bar_with_counts_and_eta(tmp_path):
    """stderr a terminal (a pseudo-terminal here): rich draws the steps' bars there, and stdout (a pipe) is the
    same text as off a terminal."""
    import pty

    master, slave = pty.openpty()
    try:
        p = subprocess.Popen([sys.executable, "-m", "generator", "ops", "bartoszewicz3", "--zeta-sweep", "--zetas", "1,2",
                              "--dt", "0.002"], cwd=tmp_path, env=dict(_env(), TERM="xterm", COLUMNS="120"),
                             stdout=subprocess.PIPE, stderr=slave, text=True)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # the terminal's other end closed: the process is done
                break
            if not data:
                break
            chunks.append(data)
        out = p.stdout.read()
        p.wait(timeout=120)
    finally:
        os.close(master)
    shown = b"".join(chunks).decode("utf-8", "replace")
    assert p.returncode == 0, shown
    assert "ζ sweep" in shown and "ETA" in shown and "/2" in shown, shown  # the step, its ETA, its count of 2
    quiet = _zetagen(["ops", "bartoszewicz3", "--zeta-sweep", "--zetas", "1,2", "--dt", "0.002"], tmp_path)
    assert out == quiet.stdout


def test_library_tasks_are_silent_without_a_reporter_and_reach_the_installed_one(capsys):
    """No reporter by default (library use): a task costs nothing visible. Installed, it gets every event, the end
    marked not ok when the step raised; uninstalled after the block, even when it raised."""
    with progress.task("a", total=2) as t:
        t.advance(2)
    assert capsys.readouterr() == ("", "")

    class Rec:
        def __init__(self):
            self.log = []

        def start(self, t):
            self.log.append(("start", t.name, t.done))

        def advance(self, t):
            self.log.append(("advance", t.name, t.done))

        def end(self, t, ok):
            self.log.append(("end", t.name, t.done, ok))

    rec = Rec()
    with pytest.raises(KeyboardInterrupt), progress.installed(rec):
        for _ in progress.track(range(2), "b"):
            pass
        with progress.task("c"):
            raise KeyboardInterrupt
    assert rec.log == [("start", "b", 0), ("advance", "b", 1), ("advance", "b", 2), ("end", "b", 2, True),
                       ("start", "c", 0), ("end", "c", 0, False)]
    with progress.task("d"):
        pass
    assert len(rec.log) == 6  # the reporter is gone after the block


def test_staged_names_carry_the_process_id(tmp_path):
    """The staging folder's name says which process owns it: what `clear_stale` reads to leave a running one."""
    with staged(tmp_path / "o") as tmp:
        assert tmp.name.startswith(f".o.zetagen-{os.getpid()}-")
        assert clear_stale(tmp_path / "o", note=lambda line: None) == [] and tmp.is_dir()
