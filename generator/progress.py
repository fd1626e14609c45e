"""Progress of the long steps, reported without knowing who (if anyone) watches.

Library code marks a step with `with task("workspace Gram matrix", total=N) as t: ... t.advance()`; what
happens then is the installed reporter's business. None is installed by default (library use, the tests): a
task then costs one attribute look-up per advance. The CLI installs one (`installed`): `RichReporter` on a
terminal (a bar with counts and ETA per step, `announce`d steps printed as they start and end) or
`JsonReporter` for --json (one JSON object per event on stderr, stdout keeps the command's result).
"""
from __future__ import annotations

import json
import sys
import threading
import time
from contextlib import contextmanager
from typing import IO, Iterator, Protocol


class Reporter(Protocol):
    """Receives the events of every task; `done` counts units advanced so far, `total` is None when unknown."""

    def start(self, t: "Task") -> None: ...

    def advance(self, t: "Task") -> None: ...

    def end(self, t: "Task", ok: bool) -> None: ...


_state: dict = {"reporter": None, "pending": None, "first": None}


def on_first_task(callback) -> None:
    """Call `callback()` once, when the next task starts (None: no call). The CLI prints a long command's estimate
    this way: once its long work begins, after its arguments were checked, so bad input still gets its one line."""
    _state["first"] = callback


def interrupt(exc: type[BaseException] | None) -> None:
    """Raise `exc` (KeyboardInterrupt or a subclass) at every task's start and advance from now on (None: no more).
    The CLI's signal handlers raise it where the signal lands too; this is for where that one is lost: a
    signal taken inside a CasADi call can have its exception swallowed there, and the step would run on."""
    _state["pending"] = exc


def interrupted() -> type[BaseException] | None:
    """The exception `interrupt` set, None when none is pending."""
    return _state["pending"]


def check_interrupt() -> None:
    """Raise the exception `interrupt` set, if any: where work is about to be committed (generator.outputs)."""
    if _state["pending"] is not None:
        raise _state["pending"]()


class Task:
    """One step in progress: `name`, `done` units of `total` (None: unknown), `announce`d or not."""

    __slots__ = ("name", "total", "done", "announce", "started", "_reporter", "handle")

    def __init__(self, name: str, total: int | None, announce: bool, reporter: Reporter | None):
        self.name, self.total, self.done, self.announce = name, total, 0, announce
        self.started = time.monotonic()
        self._reporter = reporter
        self.handle = None  # the reporter's own (rich's task id)

    def advance(self, k: int = 1) -> None:
        """k more units done."""
        self.done += k
        check_interrupt()
        if self._reporter is not None:
            self._reporter.advance(self)


@contextmanager
def task(name: str, total: int | None = None, announce: bool = False) -> Iterator[Task]:
    """A step of `total` units (None: unknown) named `name`; `announce`: a step a person wants named as it starts
    and ends (each `verify` check), not only a bar. The end event is sent on every way out; an exception
    (KeyboardInterrupt included) goes on after it."""
    check_interrupt()
    first = _state["first"]
    if first is not None:
        _state["first"] = None
        first()
    rep = _state["reporter"]
    t = Task(name, None if total is None else int(total), announce, rep)
    if rep is None:
        yield t
        return
    rep.start(t)
    ok = False
    try:
        yield t
        ok = True
    finally:
        rep.end(t, ok)


def track(items, name: str, total: int | None = None):
    """The items of an iterable, one advance each (total: len(items) where it has one)."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)
    with task(name, total) as t:
        for x in items:
            yield x
            t.advance()


@contextmanager
def installed(reporter: Reporter | None) -> Iterator[None]:
    """`reporter` receives every task's events inside the block (None: none does); the previous one after it."""
    before = _state["reporter"]
    _state["reporter"] = reporter
    try:
        yield
    finally:
        _state["reporter"] = before
        close = getattr(reporter, "close", None)
        if close is not None:
            close()


class JsonReporter:
    """One JSON object a line per event on `stream` (stderr): {"event": "start"|"advance"|"end", "task", "done",
    "total"}; an end that an exception cut short has "ok": false. Lines from several threads (verify's build
    scripts run beside its other checks) stay whole."""

    def __init__(self, stream: IO[str] | None = None):
        self.stream = stream
        self.lock = threading.Lock()

    def _emit(self, event: str, t: Task, **extra) -> None:
        line = json.dumps({"event": event, "task": t.name, "done": t.done, "total": t.total, **extra}) + "\n"
        with self.lock:
            s = self.stream if self.stream is not None else sys.stderr
            s.write(line)
            s.flush()

    def start(self, t: Task) -> None:
        self._emit("start", t)

    def advance(self, t: Task) -> None:
        self._emit("advance", t)

    def end(self, t: Task, ok: bool) -> None:
        self._emit("end", t, **({} if ok else {"ok": False}))


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class RichReporter:
    """rich's progress bars on stderr: description, bar, done/total, elapsed, ETA; an announced step is a line
    when it starts and one when it ends (with its time). The display is there while a task is (transient: the
    bars go when their steps end, the announced lines stay). Safe from several threads (one lock)."""

    def __init__(self):
        from rich.console import Console

        self.console = Console(stderr=True)
        self.progress = None
        self.lock = threading.RLock()

    def _bars(self):
        if self.progress is None:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)

            self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=self.console,
                                     transient=True, redirect_stderr=True, refresh_per_second=4,  # about 1 % of a core
                                     # the command's result stays on stdout when that is a file or a pipe; on the
                                     # terminal too, it goes above the bars (through rich) instead of through them
                                     redirect_stdout=_isatty(sys.stdout))
            self.progress.start()
        return self.progress

    def start(self, t: Task) -> None:
        with self.lock:
            bars = self._bars()
            if t.announce:
                bars.console.print(f"[dim]…[/dim] {t.name}", highlight=False)
            t.handle = (bars, bars.add_task(t.name, total=t.total))

    def advance(self, t: Task) -> None:
        with self.lock:
            bars, tid = t.handle
            bars.update(tid, completed=t.done)

    def end(self, t: Task, ok: bool) -> None:
        with self.lock:
            bars, tid = t.handle
            bars.remove_task(tid)
            if t.announce:
                mark = "done" if ok else "stopped"
                bars.console.print(f"[dim]{mark}[/dim] {t.name} ({time.monotonic() - t.started:.1f} s)", highlight=False)
            if not bars.tasks and bars is self.progress:  # nothing in progress: the display goes, so what the
                self.close()  # command prints next is alone

    def close(self) -> None:
        with self.lock:
            if self.progress is not None:
                self.progress.stop()
                self.progress = None
