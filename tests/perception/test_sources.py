"""Inputs of the log run: the depth topic, the camera intrinsics, the pose source."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mavtool.camera import D435I_DEPTH
from mavtool.errors import BadInput
from mavtool.perception.sources import check_camera

CAM = D435I_DEPTH


def test_unusable_intrinsics_are_bad_input() -> None:
    assert check_camera(CAM, Path("x.mcap"), "/cam/info") is CAM
    for change, msg in (({"fx": 0.0}, "fx=0"), ({"fy": float("nan")}, "fy=nan"), ({"cx": float("inf")}, "cx=inf"),
                        ({"width": 0}, "image size 0x240"), ({"distortion": (0.0, float("nan"), 0.0, 0.0)}, "distortion")):
        cam = dataclasses.replace(CAM, **change)
        with pytest.raises(BadInput) as err:
            check_camera(cam, Path("x.mcap"), "/cam/info")
        assert err.value.topic == "/cam/info" and msg in err.value.problem and "x.mcap" in str(err.value)
    with pytest.raises(BadInput, match=r"x\.mcap: unusable camera intrinsics \(truth metadata\)"):
        check_camera(dataclasses.replace(CAM, fx=-1.0), Path("x.mcap"), "truth metadata")


class Info:
    def __init__(self, msgtype: str, count: int = 10) -> None:
        self.msgtype = msgtype
        self.count = count


class FakeLog:
    """What the source choice reads of a log: its path, topics (type, count) and their roles."""

    def __init__(self, topics: dict[str, tuple[str, str | None]]) -> None:
        self.path = Path("x.mcap")
        self.topics = {t: Info(msgtype) for t, (msgtype, _) in topics.items()}
        self._roles = {t: role for t, (_, role) in topics.items()}

    def topics_by_role(self, role: str) -> list[str]:
        return [t for t, r in self._roles.items() if r == role]


IMAGE, COMPRESSED = "sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"
POSE = "geometry_msgs/msg/PoseStamped"


def test_the_raw_depth_topic_is_taken_before_a_compressed_one() -> None:
    from mavtool.perception.sources import pick_depth_topic

    log = FakeLog({"/d/compressed": (COMPRESSED, "depth"), "/d/raw": (IMAGE, "depth"), "/ir": (IMAGE, "infra_left")})
    assert pick_depth_topic(log, None) == "/d/raw"
    assert pick_depth_topic(log, "/d/compressed") == "/d/compressed"


def test_depth_topic_choice_hints_name_the_parameter() -> None:
    from mavtool.perception.sources import pick_depth_topic

    two = FakeLog({"/a/depth": (IMAGE, "depth"), "/b/depth": (IMAGE, "depth")})
    with pytest.raises(BadInput) as err:
        pick_depth_topic(two, None)
    assert err.value.hint == "choose one with {depth_topic}" and "/a/depth, /b/depth" in err.value.problem
    none = FakeLog({"/ir": (IMAGE, "infra_left")})
    with pytest.raises(BadInput) as err:
        pick_depth_topic(none, None)
    assert err.value.hint == "give {depth_topic}" and "/ir" in err.value.problem
    assert str(err.value).endswith("; give depth_topic=")  # as a library caller reads it


def test_pose_choice_hints_name_the_parameters() -> None:
    from mavtool.perception.sources import pick_poses

    def no_file(spec: str) -> None:
        raise AssertionError(spec)

    two = FakeLog({"/d": (IMAGE, "depth"), "/vrpn_client_node/a/pose": (POSE, "mocap_pose"),
                   "/vrpn_client_node/b/pose": (POSE, "mocap_pose")})
    with pytest.raises(BadInput) as err:
        pick_poses(two, two.path, None, None, None, no_file)
    assert err.value.hint == "give {pose}" and "/vrpn_client_node/a/pose" in err.value.problem
    with pytest.raises(BadInput) as err:
        pick_poses(two, two.path, "mocap:/vrpn_client_node/a/pose", None, None, no_file)
    assert err.value.hint == "give {camera_in_marker}" and err.value.topic == "/vrpn_client_node/a/pose"
    choice = pick_poses(two, two.path, "mocap:/vrpn_client_node/a/pose", None, {"T_M_C": np.eye(4).tolist()}, no_file)
    assert choice.topic == "/vrpn_client_node/a/pose" and np.array_equal(choice.T_X_C, np.eye(4))


@pytest.mark.parametrize(("command", "names"), [
    (("detect",), ("depth_topic", "pose", "camera_in_marker", "obstacle_sizes")),
    (("plan", "replay"), ("depth_topic", "pose", "camera_in_marker")),
])
def test_the_hinted_parameters_are_options_of_the_commands(command: tuple[str, ...], names: tuple[str, ...]) -> None:
    """The command line spells a hint's names as the options of the same click names."""
    import click

    from mavtool.cli import cli

    ctx = click.Context(cli)
    cmd: click.Command | None = cli
    for word in command:
        assert isinstance(cmd, click.Group)
        cmd = cmd.get_command(ctx, word)
    assert cmd is not None
    have = {p.name for p in cmd.params}
    assert set(names) <= have, set(names) - have
