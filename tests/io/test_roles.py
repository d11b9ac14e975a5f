"""io.roles.pick_topic on a fake topic index (no log needed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

from mavtool.errors import BadInput
from mavtool.io.roles import pick_topic, topic_role


@dataclass(frozen=True)
class Info:
    msgtype: str
    count: int = 5


@dataclass
class FakeLog:
    topics: dict[str, Any]
    path: str = "fake.mcap"

    def topics_by_role(self, role: str) -> list[str]:
        return sorted(t for t, m in self.topics.items() if topic_role(t, m.msgtype) == role)


DEPTH = "sensor_msgs/msg/Image"


def pick(log: FakeLog, given: str | None = None) -> str:
    return pick_topic(log, "depth", given, param="depth_topic", what="depth image", types={DEPTH})


def test_the_one_topic_with_the_role() -> None:
    log = FakeLog({"/camera/depth/image_rect_raw": Info(DEPTH), "/camera/color/image_raw": Info(DEPTH)})
    assert pick(log) == "/camera/depth/image_rect_raw"


def test_none_and_several_name_the_parameter() -> None:
    with pytest.raises(BadInput) as e:
        pick(FakeLog({"/camera/color/image_raw": Info(DEPTH)}))
    assert e.value.render(lambda n: "--" + n.replace("_", "-")).endswith("; give --depth-topic")
    assert str(e.value) == ("fake.mcap: no depth image topic found (depth image topics in the log: none; other candidates: "
                            "/camera/color/image_raw (Image)); give depth_topic=")
    two = FakeLog({"/a/depth/x": Info(DEPTH), "/b/depth/y": Info(DEPTH)})
    with pytest.raises(BadInput, match=r"several depth image topics \(/a/depth/x, /b/depth/y\); choose one with"):
        pick(two)
    # a command without the option drops the hint instead of naming a flag it lacks
    with pytest.raises(BadInput) as e:
        pick(two)
    assert e.value.render(lambda n: None) == "fake.mcap: several depth image topics (/a/depth/x, /b/depth/y)"


def test_given_topic_is_checked() -> None:
    log = FakeLog({"/d/depth": Info(DEPTH), "/imu": Info("sensor_msgs/msg/Imu"), "/empty/depth": Info(DEPTH, 0)})
    assert pick(log, "/d/depth") == "/d/depth"
    with pytest.raises(BadInput, match=r"fake.mcap: /nope: no such topic in the log"):
        pick(log, "/nope")
    with pytest.raises(BadInput, match=r"/imu: type sensor_msgs/msg/Imu is not a depth image type"):
        pick(log, "/imu")
    with pytest.raises(BadInput, match=r"/empty/depth: depth image topic has no messages"):
        pick(log, "/empty/depth")
