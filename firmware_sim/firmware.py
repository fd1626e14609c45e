"""Firmware in the loop: the generated controller as a bare-metal image on an emulated Cortex-M.

`build` links the controller with the start-up code, linker script and message
loop of `firmware_sim/firmware/` for QEMU's mps2-an386 (Cortex-M4F, hard float)
or mps2-an385 (Cortex-M3, soft float: fixed point, or double/float in software),
with arm-none-eabi-gcc and newlib (semihosting for stdio). `Firmware` runs it
under qemu-system-arm and exchanges one message per control sample (see
firmware/main.c): words of the scalar's bit patterns with an FNV-1a check, so a
corrupted, truncated or out-of-order answer is detected and raised, never used;
an answer that does not come within `timeout` seconds stops the run.
`instructions` counts, exactly, the instructions between the two markers around
one step, from QEMU's execution trace with one instruction per translation block.
"""
from __future__ import annotations

import re
import selectors
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

TARGETS = {
    "cortex-m4": ("mps2-an386", ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]),
    "cortex-m3": ("mps2-an385", ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"]),
}
# The clock of the class of part each control-rate figure assumes (at one instruction per cycle at best): a
# Cortex-M4F runs at up to 168 MHz in its common parts (STM32F4), a Cortex-M3 at up to 72 MHz (STM32F103; the
# faster M3 parts, 120 MHz, are the exception).
CLOCKS_HZ = {"cortex-m4": 168e6, "cortex-m3": 72e6}
CLOCK_PARTS = {"cortex-m4": "168 MHz, an STM32F4-class Cortex-M4F", "cortex-m3": "72 MHz, an STM32F103-class Cortex-M3"}


class FirmwareError(RuntimeError):
    """The firmware answered wrongly, not at all, or could not be built; `missing` names the tool that is not
    installed when that is why."""

    def __init__(self, message: str, missing: str | None = None) -> None:
        super().__init__(message)
        self.missing = missing


@dataclass(frozen=True)
class Image:
    elf: Path
    target: str
    scalar: str
    n: int
    text: int
    data: int
    bss: int
    stack: int  # bytes: the step's frame and the frames of what it calls in the generated file (-fstack-usage)
    markers: tuple[int, int]  # addresses of zg_marker_begin, zg_marker_end


def _need(tool: str, package: str) -> str:
    path = shutil.which(tool)
    if path is None:
        raise FirmwareError(f"{tool} is not installed (apt-get install {package})", missing=tool)
    return path


def build(directory: str | Path, prefix: str, scalar: str, n: int, target: str = "cortex-m4", out: str | Path | None = None) -> Image:
    """Link the generated controller in `directory` into a firmware image for `target`."""
    if target not in TARGETS:
        raise FirmwareError(f"target {target!r}: expected one of {', '.join(TARGETS)}")
    gcc = _need("arm-none-eabi-gcc", "gcc-arm-none-eabi libnewlib-arm-none-eabi")
    directory = Path(directory).resolve()
    out = Path(out or tempfile.mkdtemp(prefix="zetagen-fw-"))
    out.mkdir(parents=True, exist_ok=True)
    fw = resources.files("firmware_sim").joinpath("firmware")
    for name in ("startup.c", "main.c", "link.ld"):
        (out / name).write_text(fw.joinpath(name).read_text())
    _, flags = TARGETS[target]
    elf = out / f"{prefix}-{target}.elf"
    cmd = [gcc, *flags, "-O2", "-std=c99", "-ffunction-sections", "-fstack-usage", "--specs=rdimon.specs", "-nostartfiles",
           "-T", str(out / "link.ld"), f"-I{directory}", f"-DZG_HEADER=\"{prefix}.h\"", f"-DZG_PREFIX={prefix}", f"-DZG_N={n}",
           str(out / "startup.c"), str(out / "main.c"), str(directory / f"{prefix}.c"), "-o", str(elf), "-lm"]
    r = subprocess.run(cmd, cwd=out, capture_output=True, text=True)
    if r.returncode != 0:
        raise FirmwareError("firmware build failed: " + (r.stderr.strip().splitlines() or ["?"])[0])
    size = subprocess.run(["arm-none-eabi-size", str(elf)], capture_output=True, text=True).stdout.splitlines()[-1].split()
    stack = 0
    su = sorted(out.glob(f"*{prefix}.su"))
    if su:  # straight-line code: the step's frame plus the deepest helper it calls (libm's frames not included)
        frames = {m.group(1): int(m.group(2)) for m in re.finditer(r":(\w+)\s+(\d+)\s+\w+", su[0].read_text())}
        step = frames.get(f"{prefix}_step", 0)
        # neither P_init nor P_reference (generate --reference) is called by the step
        not_called = (f"{prefix}_step", f"{prefix}_init", f"{prefix}_reference")
        stack = step + max([v for k, v in frames.items() if k not in not_called], default=0)
    syms = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True).stdout
    addr = {line.split()[-1]: int(line.split()[0], 16) & ~1 for line in syms.splitlines() if len(line.split()) == 3}
    return Image(elf, target, scalar, n, int(size[0]), int(size[1]), int(size[2]), stack,
                 (addr["zg_marker_begin"], addr["zg_marker_end"]))


def qemu_command(image: Image, trace: Path | None = None) -> list[str]:
    machine, _ = TARGETS[image.target]
    cmd = [_need("qemu-system-arm", "qemu-system-arm"), "-M", machine, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-kernel", str(image.elf)]
    if trace is not None:
        cmd += ["-singlestep", "-d", "exec,nochain", "-D", str(trace)]
    return cmd


def fnv(seq: int, words) -> int:
    h = 2166136261
    for w in [seq & 0xFFFFFFFF, *words]:
        h = ((h ^ int(w)) * 16777619) & 0xFFFFFFFF
    return h


class Firmware:
    """A running firmware image: `step(state, q, qd, qr, qdr, qddr) -> tau` like the Python laws (the state lives
    in the firmware; `initial_state()` is None). Values go as the scalar's bit patterns; for fixed point the
    arguments are rounded into their Q formats (`frac`) as the host build does."""

    def __init__(self, command: list[str], scalar: str, n: int, frac: dict[str, int] | None = None, timeout: float = 10.0) -> None:
        self.scalar, self.n, self.frac, self.timeout = scalar, n, frac or {}, timeout
        self._dtype = {"double": np.float64, "float": np.float32, "q": np.int32}[scalar]
        self.words = 2 if scalar == "double" else 1
        self.seq = 0
        self._buf = b""
        self.proc = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self._sel = selectors.DefaultSelector()
        self._sel.register(self.proc.stdout, selectors.EVENT_READ)
        banner = self._line()
        if banner.split() != ["R", str(n), str(self.words)]:
            self.close()
            raise FirmwareError(f"the firmware did not start as expected: {banner!r} (expected 'R {n} {self.words}')")

    def _line(self) -> str:
        deadline = time.monotonic() + self.timeout
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not self._sel.select(left):
                self.close()
                raise FirmwareError(f"the firmware did not answer within {self.timeout:g} s")
            chunk = self.proc.stdout.read1(65536)
            if not chunk:
                self.close()
                raise FirmwareError("the firmware stopped (end of its output)")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode(errors="replace")

    def initial_state(self):
        return None

    def _words(self, x) -> np.ndarray:
        if self.scalar == "q":
            return x.view(np.uint32)
        return np.ascontiguousarray(x, dtype=self._dtype).view(np.uint32)

    def send(self, words, seq: int | None = None, corrupt: bool = False) -> None:
        seq = self.seq if seq is None else seq
        chk = fnv(seq, words) ^ (1 if corrupt else 0)
        msg = "S " + " ".join(f"{w:x}" for w in [seq, *words, chk]) + "\n"
        self.proc.stdin.write(msg.encode())
        self.proc.stdin.flush()

    def receive(self, seq: int) -> np.ndarray:
        line = self._line()
        parts = line.split()
        if not parts or parts[0] == "E":
            raise FirmwareError(f"the firmware rejected sample {seq}: {line!r}")
        try:
            got = [int(p, 16) for p in parts[1:]]
        except ValueError:
            raise FirmwareError(f"garbled answer to sample {seq}: {line!r}") from None
        if parts[0] != "T" or len(got) != self.n * self.words + 2:
            raise FirmwareError(f"truncated or malformed answer to sample {seq}: {line!r}")
        if got[0] != seq or fnv(got[0], got[1:-1]) != got[-1]:
            raise FirmwareError(f"answer to sample {seq} fails its check (sequence {got[0]}): {line!r}")
        raw = np.array(got[1:-1], dtype=np.uint32).view(self._dtype)
        if self.scalar == "q":
            return raw.astype(float) * 2.0 ** -self.frac["tau"]
        return raw.astype(float)

    def step(self, state, q, qd, qr, qdr, qddr) -> np.ndarray:
        vals = []
        for x, name in zip((q, qd, qr, qdr, qddr), ("q", "qd", "qr", "qdr", "qddr")):
            if self.scalar == "q":
                v = np.clip(np.round(np.asarray(x, dtype=float) * 2.0 ** self.frac[name]), -(2**31 - 1), 2**31 - 1)
                vals.append(v.astype(np.int32))
            else:
                vals.append(np.asarray(x, dtype=self._dtype))
        words = np.concatenate([self._words(v) for v in vals])
        self.send(words)
        tau = self.receive(self.seq)
        self.seq += 1
        return tau

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write(b"Q\n")
                self.proc.stdin.flush()
                self.proc.wait(timeout=2)
            except (BrokenPipeError, subprocess.TimeoutExpired, ValueError):
                self.proc.kill()
                self.proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def instructions(image: Image, frac: dict[str, int] | None, samples: list[tuple], timeout: float = 60.0) -> list[int]:
    """Exact instructions of each step for the given samples (q, qd, qr, qdr, qddr), from the execution trace."""
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "trace.log"
        with Firmware(qemu_command(image, log), image.scalar, image.n, frac, timeout) as fw:
            for s in samples:
                fw.step(None, *s)
        begin, end = image.markers
        counts, inside, k = [], False, 0
        pat = re.compile(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/")
        with open(log) as f:
            for line in f:
                m = pat.match(line)
                if not m:
                    continue
                pc = int(m.group(1), 16)
                if pc == begin:
                    inside, k = True, -1  # the marker's own instruction is not the step's
                elif pc == end and inside:
                    counts.append(k)
                    inside = False
                if inside:
                    k += 1
        return counts
