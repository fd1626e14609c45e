"""Where the commands write: every output path checked before the work starts, and written so that nothing is
left half-written.

A command that writes a folder (`generate`, `demo`, `paper`, `pareto`, `simulate --plots`) stages it in a
temporary folder beside the target (`staged`) and moves it into place at the end: a new folder by one rename,
into an existing one file by file (`os.replace`, so each file is the old one or the new one, never part of
one). A command that writes one file (`import-urdf --out`, `paper --doc`) writes a temporary file beside it
and renames it (`write_file`). The temporary is removed on every path out, an exception or Ctrl-C included.
What the file system refuses (a path under a file, a read-only folder, a full disk) is an InputError naming
the option and the path, so the CLI prints one line and exits 2.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from .errors import InputError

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
    and has a writable folder as its parent (it is created; missing parents are not, so a typo is caught)."""
    if path is None or str(path).strip() == "":
        raise InputError(_SOURCE, field, "" if path is None else str(path), "a folder to write into (not empty)")
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise InputError(_SOURCE, field, str(p), "a folder (this is an existing file)")
        if not os.access(p, os.W_OK | os.X_OK):
            raise InputError(_SOURCE, field, str(p), "a folder zetagen may write (it is read-only)")
        return p
    _parent_ok(field, p, "a folder")
    return p


def check_file(path: str | os.PathLike | None, field: str = "--out") -> Path:
    """An output file, checked before any work: a non-empty path that is not a folder, in a writable folder."""
    if path is None or str(path).strip() == "":
        raise InputError(_SOURCE, field, "" if path is None else str(path), "a file to write (not empty)")
    p = Path(path)
    if p.is_dir():
        raise InputError(_SOURCE, field, str(p), "a file (this is an existing folder)")
    _parent_ok(field, p, "a file")
    return p


def write_file(path: str | os.PathLike, text: str, field: str = "--out") -> Path:
    """Write `text` to `path` by a temporary file beside it and a rename: the file is the old or the new one."""
    p = check_file(path, field)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.zetagen-", suffix=".tmp", dir=p.absolute().parent)
    except OSError as e:
        raise _refused(field, p, e) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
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
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.absolute().name}.zetagen-", dir=parent))
    except OSError as e:
        raise _refused(field, out, e) from None
    try:
        yield tmp
        try:
            if replace and out.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{out.absolute().name}.old-", dir=parent))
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
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _merge(src: Path, dst: Path) -> None:
    """Move every file under src to the same place under dst, each by os.replace."""
    for root, _dirs, files in os.walk(src):
        rel = Path(root).relative_to(src)
        (dst / rel).mkdir(exist_ok=True)
        for name in sorted(files):
            os.replace(Path(root) / name, dst / rel / name)
