"""SDU's ur_rtde control interface against the emulated controller.

`RTDEControlInterface` connects through the dashboard server, RTDE and a script
interface (30003), uploads its own control program and waits for it to signal that it
runs. The emulator does not interpret URScript, so that program never signals: the
client gives up. What must hold: the emulator says what it did with the foreign
program, keeps serving, and spinetwin's driver connecting afterwards proves that the
program running is its own. Simulated rig.
"""

import os
import signal
import subprocess
import tempfile
import time

import pytest
import rtde_control
import rtde_receive

BIN = os.environ.get("SPINETWIN_BIN", "target/release/spinetwin")


def test_a_foreign_control_program_is_reported_and_our_driver_still_proves_its_own():
    rig = os.path.join(tempfile.mkdtemp(), "rig.toml")
    emu = subprocess.Popen(
        [BIN, "emulate", "--no-serial", "--no-render", "--duration-s", "120", "--write-rig", rig],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        t0 = time.time()
        while not os.path.exists(rig):
            assert emu.poll() is None, emu.stdout.read()
            assert time.time() - t0 < 30, "no rig file from spinetwin emulate"
            time.sleep(0.1)
        t0 = time.time()
        with pytest.raises(RuntimeError):
            rtde_control.RTDEControlInterface("127.0.0.1")
        assert time.time() - t0 < 30
        # Still serving.
        assert emu.poll() is None
        r = rtde_receive.RTDEReceiveInterface("127.0.0.1")
        try:
            assert r.isConnected() and len(r.getActualQ()) == 6
        finally:
            r.disconnect()
        pre = subprocess.run(
            [BIN, "preflight", "--rig", rig, "--seconds", "1"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=60,
        )
        assert pre.returncode == 0, pre.stdout
        assert "[ ok ] robot: our control program runs (token and heartbeat)" in pre.stdout, pre.stdout
    finally:
        if emu.poll() is None:
            emu.send_signal(signal.SIGINT)
        try:
            out = emu.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            emu.kill()
            out = emu.communicate()[0]
    # The emulator said what came: the client's dashboard commands and its program,
    # discarded or held, never run as ours.
    assert "get serial number" in out, out
    discarded = "the last discarded script:" in out
    held = "scripts from other clients" in out and " 0 scripts from other clients" not in out
    assert discarded or held, out
    assert "the program loaded at the end: spinetwin_control" in out, out
