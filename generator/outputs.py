"""Where the commands write: every output path checked before the work starts, and written so that nothing is
left half-written.

A command that writes a folder (`generate`, `demo`, `paper`, `pareto`, `simulate --plots`) stages it in a
temporary folder beside the target (`staged`) and moves it into place at the end: a new folder by one rename,
into an existing one file by file (`os.replace`, so each file is the old one or the new one, never part of
one). A command that writes one file (`import-urdf --out`, `paper --doc`) writes a temporary file beside it
and renames it (`write_file`). The temporary is removed on every path out, an exception or Ctrl-C included
(and SIGTERM, which the CLI turns into the same exception). Only SIGKILL (or a power cut) leaves one: its name
carries the process id (`.NAME.zetagen-PID-XXXX`), so the next run into the same output removes it once that
process is gone (`clear_stale`), with a one-line note, and leaves alone one whose process still runs.
What the file system refuses (a path under a file, a read-only folder, a full disk) is an InputError naming
the option and the path, so the CLI prints one line and exits 2.
"""
from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import InputError
from .progress import check_interrupt

_SOURCE = "command line"


def _refused(field: str, path: Path, e: OSError) -> InputError:
    why = e.strerror or type(e).__name__
    return InputError(_SOURCE, field, str(path), f"a path zetagen can write ({why})")


def _parent_ok(field: str, path: Path, kind: str) -> None:
    parent = path.absolute().parent
    shown = str(path.parent)
    if not parent.exists():
        raise InputError(_SOURCE, field, str(path), f"{kind} in an existing folder ({shown} does not exist)")
    if not parent.is_dir():
        raise InputError(_SOURCE, field, str(path), f"{kind} in a folder ({shown} is not a folder)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(_SOURCE, field, str(path), f"{kind} in a folder zetagen may write ({shown} is read-only)")


def check_dir(path: str | os.PathLike | None, field: str = "--out") -> Path:
    """An output folder, checked before any work: a non-empty path that is a writable folder, or does not exist
    and has a writable folder as its parent (it is created; missing parents are not, so a typo is caught).
    What a killed run left beside it goes (`clear_stale`)."""
    if path is None or str(path).strip() == "":
        raise InputError(_SOURCE, field, "" if path is None else str(path), "a folder to write into (not empty)")
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise InputError(_SOURCE, field, str(p), "a folder (this is an existing file)")
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(_SOURCE, field, str(p), "a folder zetagen may write (it is read-only)")
        clear_stale(p)
        return p
    _parent_ok(field, p, "a folder")
    clear_stale(p)
    return p


def check_file(path: str | os.PathLike | None, field: str = "--out") -> Path:
    """An output file, checked before any work: a non-empty path that is not a folder, in a writable folder."""
    if path is None or str(path).strip() == "":
        raise InputError(_SOURCE, field, "" if path is None else str(path), "a file to write (not empty)")
    p = Path(path)
    if p.is_dir():
        raise InputError(_SOURCE, field, str(p), "a file (this is an existing folder)")
    _parent_ok(field, p, "a file")
    clear_stale(p)
    return p


def _alive(pid: int) -> bool:
    """Whether process `pid` runs (on this machine); on Windows, where os.kill(pid, 0) would end it, always True."""
    if os.name == "nt":
        return True
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _staging_prefix(out: Path, kind: str = "zetagen") -> str:
    return f".{out.absolute().name}.{kind}-{os.getpid()}-"


def clear_stale(path: str | os.PathLike, note=None) -> list[Path]:
    """Remove what a killed run left beside the output `path`: staging folders and temporary files named
    `.NAME.zetagen-PID-...` (and the `.NAME.old-PID-...` a replace moves the old folder into) whose process PID is
    gone, and those of zetagen before the names carried a PID (`.NAME.zetagen-XXXXXXXX`). An old folder set aside
    by a replace that was killed before the new one moved in goes back to `path` when `path` is missing. `note`
    gets one line per removal (default: printed on stderr). Returns what was removed or restored."""
    out = Path(path).absolute()
    parent, name = out.parent, out.name
    if note is None:
        def note(line: str) -> None:
            print(line, file=sys.stderr)
    done = []
    # tempfile's names end in 8 of [a-z0-9_]: nothing else (a user's `.NAME.old-notes`) matches
    pattern = re.compile(rf"\.{re.escape(name)}\.(zetagen|old)-(?:(\d+)-)?[a-z0-9_]{{8}}(?:\.tmp)?")
    try:
        entries = sorted(parent.iterdir())
    except OSError:
        return done
    for p in entries:
        m = pattern.fullmatch(p.name)
        if m is None or (m.group(2) is not None and _alive(int(m.group(2)))):
            continue
        kept = p / "d"
        if m.group(1) == "old" and kept.is_dir() and not os.path.lexists(out):
            try:
                os.rename(kept, out)
                note(f"zetagen: restored {out.name} from {p.name}, set aside by an interrupted run that replaced it")
            except OSError:
                pass
        try:
            shutil.rmtree(p) if p.is_dir() and not p.is_symlink() else p.unlink()
        except OSError:
            continue
        note(f"zetagen: removed {p.name} beside {out.name}, left by an interrupted run"
             + ("" if m.group(2) is None else f" (process {m.group(2)})"))
        done.append(p)
    return done


def write_file(path: str | os.PathLike, text: str, field: str = "--out") -> Path:
    """Write `text` to `path` by a temporary file beside it and a rename: the file is the old or the new one."""
    p = check_file(path, field)
    try:
        fd, tmp = tempfile.mkstemp(prefix=_staging_prefix(p), suffix=".tmp", dir=p.absolute().parent)
    except OSError as e:
        raise _refused(field, p, e) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        check_interrupt()
        os.replace(tmp, p)
    except OSError as e:
        raise _refused(field, p, e) from None
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)
    return p


@contextmanager
def staged(path: str | os.PathLike, field: str = "--out", replace: bool = False) -> Iterator[Path]:
    """A temporary folder beside the output folder `path` to write into; at the end of the block its files move
    into `path`: a new folder by one rename; an existing one file by file, keeping files the block did not write,
    or, with replace, replaced whole. The temporary goes on every path out (exceptions, KeyboardInterrupt)."""
    out = check_dir(path, field)
    parent = out.absolute().parent
    prefix = _staging_prefix(out)
    tmp = None
    try:
        try:
            tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
        except OSError as e:
            raise _refused(field, out, e) from None
        yield tmp
        check_interrupt()  # a signal whose exception a CasADi call swallowed: the output is not moved in
        try:
            if replace and out.exists():
                old = Path(tempfile.mkdtemp(prefix=_staging_prefix(out, "old"), dir=parent))
                try:
                    os.rename(out, old / "d")
                    try:
                        os.rename(tmp, out)
                    except OSError:
                        os.rename(old / "d", out)  # the old folder back where it was
                        raise
                finally:
                    shutil.rmtree(old, ignore_errors=True)
            elif not out.exists():
                os.rename(tmp, out)
            else:
                _merge(tmp, out)
        except OSError as e:
            raise _refused(field, out, e) from None
    finally:
        # tmp None: a signal between mkdtemp's mkdir and its return; the folder is this process's by its name
        for left in ([tmp] if tmp is not None else list(parent.glob(prefix + "*"))):
            _remove(left)


def _remove(folder: Path, tries: int = 20) -> None:
    """rmtree until the folder is gone (at most `tries` times, 0.1 s apart). A file that another thread or process
    adds while rmtree runs makes its last rmdir fail, and ignore_errors hides it. CI once found a demo's staging
    folder left after SIGINT; the cause was not pinned down, and a late writer is one way to get there."""
    for _ in range(tries):
        if not folder.exists():
            return
        shutil.rmtree(folder, ignore_errors=True)
        if folder.exists():
            time.sleep(0.1)


def _merge(src: Path, dst: Path) -> None:
    """Move every file under src to the same place under dst, each by os.replace."""
    for root, _dirs, files in os.walk(src):
        rel = Path(root).relative_to(src)
        (dst / rel).mkdir(exist_ok=True)
        for name in sorted(files):
            os.replace(Path(root) / name, dst / rel / name)
