"""``synth --emitter on``: the projector's dots in both infrared images of every pair, nothing
else changed, and the truth says so."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from mavtool.io.log import open_log
from mavtool.sim.generate import SynthOptions, synthesize
from mavtool.sim.scenarios import get_scenario

IR = ("/camera/infra1/image_rect_raw", "/camera/infra2/image_rect_raw")


def _images(path: Path) -> dict[str, list[np.ndarray]]:
    out: dict[str, list[np.ndarray]] = {t: [] for t in IR}
    with open_log(path) as log:
        for m in log.messages(list(IR)):
            msg = m.decode()
            out[m.topic].append(np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width).astype(np.int16))
    return out


def test_emitter_adds_dots_to_both_images_and_is_recorded(tmp_path: Path) -> None:
    opts = SynthOptions(duration_s=0.2, depth_rate_hz=5.0, seed=3, show_progress=False)
    off, on = tmp_path / "off.mcap", tmp_path / "on.mcap"
    synthesize(get_scenario("vio-lab"), off, opts)
    synthesize(get_scenario("vio-lab"), on, dataclasses.replace(opts, emitter=True))
    a, b = _images(off), _images(on)
    for topic in IR:
        assert len(a[topic]) == len(b[topic]) > 0
        for x, y in zip(a[topic], b[topic], strict=True):
            d = y - x
            # the dots only add light (same noise draws): no pixel darker beyond rounding, a
            # sparse set of pixels brighter (the room's walls are 2-4 m away: the inverse-square
            # falloff leaves most dots at a few DN), the nearest dots by tens of DN
            assert d.min() >= -1 and d.max() >= 20
            bright = d > 5
            assert 0.005 < bright.mean() < 0.3, (topic, bright.mean())
    for path, state in ((off, "off"), (on, "on")):
        truth = json.loads(Path(str(path) + ".truth.json").read_text())
        assert truth["cameras"]["emitter"] == state
    # the rest of the log is the same: mocap and IMU streams
    with open_log(off) as la, open_log(on) as lb:
        for topic in ("/vrpn_client_node/mav/pose", "/camera/gyro/sample"):
            ra = [m.raw for m in la.messages([topic])]
            rb = [m.raw for m in lb.messages([topic])]
            assert ra == rb and ra, topic
