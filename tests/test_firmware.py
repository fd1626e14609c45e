"""Firmware in the loop (firmware_sim.firmware): the controller as a bare-metal image under qemu-system-arm."""
import subprocess
import sys

import numpy as np
import pytest
from conftest import FIRMWARE_TOOLS, ROOT, needs

from firmware_sim.firmware import Firmware, FirmwareError, build, fnv, qemu_command
from generator.app.verify import verify



def zetagen(*args):
    return subprocess.run([sys.executable, "-m", "generator", *args], capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = {}
    for name, extra in (("q", ["--law", "exact", "--scalar", "q"]), ("float", ["--law", "robust", "--zeta", "2", "--scalar", "float"])):
        d = tmp_path_factory.mktemp(name)
        r = zetagen("generate", "bartoszewicz3", *extra, "--dt", "0.002", "--out", str(d))
        assert r.returncode == 0, r.stderr
        out[name] = d
    return out


@needs(*FIRMWARE_TOOLS)
@pytest.mark.parametrize("name, target", [("q", "cortex-m3"), ("float", "cortex-m4")])
def test_firmware_loop_tracks_like_the_host_build(generated, name, target, tmp_path, monkeypatch):
    """The closed loop across the emulator boundary matches the host build of the same C (fixed point: identical;
    float: within 1e-3 rad, where newlib's and glibc's sinf may differ in the last bit), and one step's
    instructions are counted exactly (the same count for the same straight-line path). verify leaves no firmware
    image in the temporary directory (each used to stay there)."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    checks = {c.name: c for c in verify(generated[name], target)}
    assert not list(tmp_path.glob("zetagen-fw-*"))
    for key in (f"{target} firmware", "firmware loop", "target instructions"):
        assert checks[key].passed, (key, checks[key].detail)
    if name == "q":
        assert "max |q_fw - q_host| 0.00e+00" in checks["firmware loop"].detail
        counts = checks["target instructions"].detail.split(" per step")[0].split(", ")
        assert len(set(counts)) == 1 and int(counts[0]) > 500


@needs("arm-none-eabi-gcc", "qemu-system-arm")
def test_a_corrupted_message_is_rejected_not_used(generated):
    d = generated["q"]
    img = build(d, "bartoszewicz3", "q", 3, "cortex-m3")
    with Firmware(qemu_command(img), "q", 3, {"q": 29, "qd": 28, "qr": 29, "qdr": 28, "qddr": 27, "tau": 20}) as fw:
        fw.send(np.zeros(15, dtype=np.uint32), seq=0, corrupt=True)
        with pytest.raises(FirmwareError, match="rejected sample 0.*checksum"):
            fw.receive(0)
        # the firmware is still there, and a good message is answered
        fw.send(np.zeros(15, dtype=np.uint32), seq=1)
        assert fw.receive(1).shape == (3,)


def _fake(script: str) -> list[str]:
    return [sys.executable, "-u", "-c", script]


def test_a_truncated_answer_is_detected():
    script = "import sys; print('R 3 1'); sys.stdin.readline(); print('T 0 1 2')"
    with Firmware(_fake(script), "float", 3) as fw:
        with pytest.raises(FirmwareError, match="truncated"):
            fw.step(None, *[np.zeros(3)] * 5)


def test_an_answer_failing_its_check_is_detected():
    words = [0x3F800000] * 3
    bad = fnv(0, words) ^ 0x10
    script = f"import sys; print('R 3 1'); sys.stdin.readline(); print('T 0 ' + ' '.join(['3f800000'] * 3) + ' {bad:x}')"
    with Firmware(_fake(script), "float", 3) as fw:
        with pytest.raises(FirmwareError, match="fails its check"):
            fw.step(None, *[np.zeros(3)] * 5)


def test_an_answer_to_another_sample_is_detected():
    words = [0x3F800000] * 3
    chk = fnv(7, words)
    script = f"import sys; print('R 3 1'); sys.stdin.readline(); print('T 7 ' + ' '.join(['3f800000'] * 3) + ' {chk:x}')"
    with Firmware(_fake(script), "float", 3) as fw:
        with pytest.raises(FirmwareError, match="sequence 7"):
            fw.step(None, *[np.zeros(3)] * 5)


def test_a_silent_firmware_stops_the_run_in_time():
    import time

    script = "import sys, time; print('R 3 1'); sys.stdout.flush(); time.sleep(30)"
    t0 = time.monotonic()
    with Firmware(_fake(script), "float", 3, timeout=0.5) as fw:
        with pytest.raises(FirmwareError, match="did not answer within 0.5 s"):
            fw.step(None, *[np.zeros(3)] * 5)
    assert time.monotonic() - t0 < 5.0


def test_a_wrong_banner_is_an_error():
    with pytest.raises(FirmwareError, match="did not start"):
        Firmware(_fake("print('hello')"), "float", 3)


def test_verify_rejects_an_unknown_target(generated):
    r = zetagen("verify", str(generated["q"]), "--target", "cortex-a53")
    assert r.returncode == 2 and "--target" in r.stderr and "Traceback" not in r.stderr
