"""`spinetwin scan --igtl-serve` read by pyigtl, the client 3D Slicer's users script with.

A simulated scan (synthetic patient and images) paced at real time serves IMAGE
`Image_Reference`, TRANSFORM `ProbeToReference` and STRING `ScanState`; the test reads
them as a Slicer-side client would and checks names, sizes, spacing, the image matrix
against the probe pose sent with it, and the rate. A replay of a recording serves the
same stream. `SPINETWIN_BIN` names the spinetwin binary.
"""

import os
import re
import subprocess
import tempfile
import time

import numpy as np
import pyigtl

BIN = os.environ.get("SPINETWIN_BIN", "target/release/spinetwin")
HERE = os.path.dirname(os.path.abspath(__file__))

# The probe of the scenario files: 80 mm over 640 columns, 60 mm over 480 rows.
WIDTH_PX, HEIGHT_PX = 640, 480
SPACING_MM = 0.125
FRAME_RATE_HZ = 10.0


def short_scenario(tmp):
    """The mild file, 20 mm of climb: about 15 s of scan."""
    with open(os.path.join(HERE, "..", "..", "scenarios", "mild.toml")) as f:
        text = f.read()
    text = text.replace('top = "T1"', 'top = "T1"\nlength_mm = 20', 1)
    path = os.path.join(tmp, "short.toml")
    with open(path, "w") as f:
        f.write(text)
    return path


def tcp_from_image(u, v):
    """The probe geometry (core/src/probe.rs): +u to TCP -x, depth along +z (mm)."""
    return np.array([-(u - WIDTH_PX / 2) * SPACING_MM, 0.0, v * SPACING_MM, 1.0])


def serve_and_read(args, limit_s=90):
    """Run spinetwin with `--igtl-serve 127.0.0.1:0`, read every message it serves until
    it ends. Returns [(wall time, message)] and the process's output."""
    p = subprocess.Popen(
        [BIN, *args, "--igtl-serve", "127.0.0.1:0", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = []
    port = None
    t0 = time.time()
    while port is None:
        line = p.stdout.readline()
        assert line or p.poll() is None, "spinetwin ended: " + "".join(out)
        out.append(line)
        m = re.search(r"OpenIGTLink: serving .* on 127\.0\.0\.1:(\d+)", line)
        if m:
            port = int(m.group(1))
        assert time.time() - t0 < 60, "no server address printed: " + "".join(out)
    client = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    got = []
    try:
        while p.poll() is None and time.time() - t0 < limit_s:
            # pyigtl keeps the newest message per device: poll faster than the frames.
            for name in ("Image_Reference", "ProbeToReference", "ScanState"):
                m = client.wait_for_message(name, timeout=0)
                if m is not None:
                    got.append((time.time(), m))
            time.sleep(0.005)
    finally:
        client.stop()
        if p.poll() is None:
            p.kill()
        out.append(p.stdout.read())
        p.wait()
    return got, "".join(out)


def check_stream(got, out):
    images = [m for _, m in got if m.message_type == "IMAGE"]
    poses = {m.timestamp: m for _, m in got if m.message_type == "TRANSFORM"}
    states = [m.string for _, m in got if m.message_type == "STRING"]
    assert {(m.message_type, m.device_name) for _, m in got} == {
        ("IMAGE", "Image_Reference"),
        ("TRANSFORM", "ProbeToReference"),
        ("STRING", "ScanState"),
    }, out
    assert len(images) >= 50, f"{len(images)} frames read\n{out}"
    matched = 0
    for img in images:
        assert img.image.shape == (1, HEIGHT_PX, WIDTH_PX)
        assert img.image.dtype == np.uint8
        assert img.world_coordinate_system == "ras"
        m = np.asarray(img.ijk_to_world_matrix, dtype=float)
        spacing = np.linalg.norm(m[:3, :3], axis=0)
        assert np.allclose(spacing[:2], SPACING_MM, atol=1e-6), spacing
        # The frame lies where the pose sent with it puts the probe.
        pose = poses.get(img.timestamp)
        if pose is None:
            continue
        matched += 1
        t = np.asarray(pose.matrix, dtype=float)
        assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-5)
        for u, v in [(0, 0), (WIDTH_PX - 1, 0), (320, 240), (17, HEIGHT_PX - 1)]:
            world = m @ np.array([u, v, 0.0, 1.0])
            assert np.allclose(world[:3], (t @ tcp_from_image(u, v))[:3], atol=0.05), (u, v)
    assert matched >= 0.8 * len(images), f"{matched} of {len(images)} frames had their pose"
    # Ten frames a second on the scan's clock.
    stamps = np.array(sorted({img.timestamp for img in images}))
    period = np.median(np.diff(stamps))
    assert abs(period - 1 / FRAME_RATE_HZ) < 0.01, period
    # Some frames show the patient (not all air).
    assert max(float(img.image.mean()) for img in images) > 10
    assert any("scan" in s for s in states), states
    return images


def test_a_live_simulated_scan_serves_placed_frames_at_the_frame_rate():
    tmp = tempfile.mkdtemp()
    got, out = serve_and_read(
        ["scan", "--scenario", short_scenario(tmp), "--localizer", "oracle", "--realtime",
         "--report", os.path.join(tmp, "report.json")]
    )
    images = check_stream(got, out)
    # Paced at real time: the frames arrive about as fast as the scan's clock runs.
    walls = [w for w, m in got if m.message_type == "IMAGE"]
    span_scan = images[-1].timestamp - images[0].timestamp
    span_wall = walls[-1] - walls[0]
    assert 0.8 * span_scan < span_wall < 1.3 * span_scan, (span_scan, span_wall)
    assert re.search(r"OpenIGTLink: 1 clients, \d+ messages sent, 0 dropped", out), out


def test_a_replay_serves_the_same_stream():
    tmp = tempfile.mkdtemp()
    rec = os.path.join(tmp, "scan.mcap")
    subprocess.run(
        [BIN, "scan", "--quiet", "--scenario", short_scenario(tmp), "--localizer", "oracle",
         "--out", os.path.join(tmp, "out"), "--record", rec],
        check=True,
        capture_output=True,
    )
    got, out = serve_and_read(
        ["scan", "--backend", "replay", "--recording", rec, "--localizer", "oracle",
         "--realtime", "--report", os.path.join(tmp, "replay.json")]
    )
    check_stream(got, out)
