"""MISRA C:2012 findings of a generated controller, by cppcheck's misra addon.

The addon (cppcheck 2.10, Debian's `cppcheck` package) checks the decidable
rules it implements; without the licensed rule texts it names each finding by
its rule number only (misra-c2012-R.N), which is all the check needs. The rules
a generated controller is not held to are `EXCLUDED`, each with why; docs/c-api.md
lists them.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections import Counter
from pathlib import Path

# (rule, file) -> why a generated controller does not follow that rule there (docs/c-api.md, "MISRA C:2012"): "P.h" the
# header only, "P.c" the source only
EXCLUDED = {
    ("2.5", "P.h"): "the header's macros (P_N, P_DT, P_FRAC_*, P_REAL) are the API for the caller's code, which "
                    "uses them; the controller's own file need not",
    ("20.10", "P.c"): "-DP_REAL=float turns a double controller into the float one, choosing sinf over sin: C99 "
                      "(no _Generic) can tell a type name in #if only by token pasting (## in P_REAL_IS_)",
}

_LINE = re.compile(r"^(?P<file>[^\n:]+):(?P<line>\d+):(?P<id>misra-c2012-[\d.]+)$")


TIMEOUT = 600.0  # s: cppcheck's analysis grows faster than the file (53 s on the PUMA 560's 8051-operation adaptive law)


def timeout() -> float:
    """The time limit of one cppcheck run (s): $ZETAGEN_MISRA_TIMEOUT, else TIMEOUT. verify stays bounded on any
    controller; a run that hits it is a check not run, not a pass."""
    try:
        value = float(os.environ.get("ZETAGEN_MISRA_TIMEOUT", TIMEOUT))
    except ValueError:
        return TIMEOUT
    return value if value > 0 else TIMEOUT


def available() -> bool:
    return shutil.which("cppcheck") is not None


def findings(directory: str | Path, prefix: str) -> list[tuple[str, int, str]]:
    """(file name, line, rule) of every finding of the misra addon on P.c with P.h, excluded rules included.

    Raises RuntimeError when cppcheck does not run (not found, or an addon failure)."""
    d = Path(directory).resolve()
    # the addon reads a dump cppcheck writes beside the source: a copy keeps it out of the controller's folder
    with tempfile.TemporaryDirectory(prefix="zetagen-misra-") as tmp:
        for name in (f"{prefix}.c", f"{prefix}.h"):
            shutil.copy(d / name, Path(tmp) / name)
        cmd = ["cppcheck", "--addon=misra", "--std=c99", "--language=c", "-q", f"-I{tmp}",
               "--template={file}:{line}:{id}", str(Path(tmp) / f"{prefix}.c")]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout())
        except FileNotFoundError:
            raise RuntimeError("cppcheck not found") from None
        except subprocess.TimeoutExpired:
            lines = (d / f"{prefix}.c").read_text().count("\n")
            raise TimeoutError(f"cppcheck did not finish within {timeout():g} s on {prefix}.c ({lines} lines; "
                               f"ZETAGEN_MISRA_TIMEOUT raises the limit)") from None
    out = []
    for line in r.stderr.splitlines():
        m = _LINE.match(line.strip())
        if m:
            out.append((Path(m["file"]).name, int(m["line"]), m["id"].removeprefix("misra-c2012-")))
        elif "Bailing out" in line or "failed" in line.lower():
            raise RuntimeError(f"cppcheck: {line.strip()}")
    if r.returncode != 0:
        raise RuntimeError(f"cppcheck exited with {r.returncode}: {(r.stderr.strip().splitlines() or ['?'])[-1]}")
    return out


def counted(found: list[tuple[str, int, str]]) -> dict[str, int]:
    """Findings per rule, in rule order."""
    c = Counter(rule for _, _, rule in found)
    return dict(sorted(c.items(), key=lambda kv: tuple(int(x) for x in kv[0].split("."))))


def excluded(found: tuple[str, int, str], prefix: str) -> bool:
    """Whether a finding is of a rule `EXCLUDED` in that file."""
    name, _, rule = found
    kind = "P.h" if name == f"{prefix}.h" else "P.c" if name == f"{prefix}.c" else None
    return (rule, kind) in EXCLUDED


def checked(found: list[tuple[str, int, str]], prefix: str) -> list[tuple[str, int, str]]:
    """The findings of the rules that are checked (not `EXCLUDED` in their file)."""
    return [f for f in found if not excluded(f, prefix)]
