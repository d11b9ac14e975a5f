"""io.imu.choose_topics on a fake topic index: topics by role, and hints naming read_imu's parameters."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

from mavtool.errors import BadInput
from mavtool.io.imu import choose_topics
from mavtool.io.roles import topic_role

IMU = "sensor_msgs/msg/Imu"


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


def test_separate_topics_found_by_role() -> None:
    log = FakeLog({"/camera/accel/sample": Info(IMU), "/camera/gyro/sample": Info(IMU), "/camera/imu": Info(IMU)})
    assert choose_topics(log, None, None, None) == ("/camera/accel/sample", "/camera/gyro/sample", None)
    assert choose_topics(log, None, None, "/camera/imu") == (None, None, "/camera/imu")


def test_one_united_topic_or_the_one_imu_topic() -> None:
    assert choose_topics(FakeLog({"/camera/imu": Info(IMU)}), None, None, None) == (None, None, "/camera/imu")
    # an accel topic alone: the gyro comes from the united topic
    log = FakeLog({"/camera/accel/sample": Info(IMU), "/imu": Info(IMU)})
    assert choose_topics(log, None, None, None) == ("/camera/accel/sample", None, "/imu")


def test_several_or_no_imu_topics_hint_the_parameters() -> None:
    log = FakeLog({"/a/imu": Info(IMU), "/b/imu": Info(IMU)})
    with pytest.raises(BadInput) as exc:
        choose_topics(log, None, None, None)
    assert exc.value.problem == "several IMU topics (/a/imu, /b/imu)"
    assert str(exc.value).endswith("; choose with imu_topic= or accel_topic=/gyro_topic=")
    with pytest.raises(BadInput) as exc:
        choose_topics(FakeLog({"/cmd": Info("geometry_msgs/msg/Twist")}), None, None, None)
    assert exc.value.problem == "no sensor_msgs/Imu topic in the log"
    spelt = exc.value.render(lambda name: "--" + name.replace("_", "-"))
    assert spelt == "fake.mcap: no sensor_msgs/Imu topic in the log; give --imu-topic or --accel-topic/--gyro-topic"


@pytest.mark.parametrize("param", ["accel_topic", "gyro_topic", "imu_topic"])
def test_given_topic_is_checked(param: str) -> None:
    log = FakeLog({"/camera/imu": Info(IMU), "/cmd": Info("geometry_msgs/msg/Twist"), "/empty/imu": Info(IMU, 0)})
    given = {"accel_topic": None, "gyro_topic": None, "imu_topic": None}
    for topic, problem in (("/nope", "no such topic"), ("/cmd", "is not a IMU type"), ("/empty/imu", "has no messages")):
        with pytest.raises(BadInput, match=problem) as exc:
            choose_topics(log, **{**given, param: topic})
        assert exc.value.topic == topic
