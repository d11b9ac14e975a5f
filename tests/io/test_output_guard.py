"""Outputs never overwrite inputs, are checked up front, and appear together or not at all."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mavtool.errors import BadInput, GateFailed, UsageError
from mavtool.io.output import (
    Output,
    atomic_path,
    atomic_write,
    check_writable,
    guard_outputs,
    make_dirs,
    output_transaction,
    protect_inputs,
    write_json,
)


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def log(tmp_path: Path) -> Path:
    p = tmp_path / "flight.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    return p


def test_output_equal_to_an_input_is_refused(log: Path, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="overwrite the input"):
        protect_inputs([log], [Output("--json", log)])
    # the same file under another name: a relative path, a hard link, a symbolic link
    os.chdir(tmp_path)
    with pytest.raises(UsageError):
        protect_inputs([log], [Output("--json", Path("flight.mcap"))])
    os.link(log, tmp_path / "hard.mcap")
    (tmp_path / "soft.mcap").symlink_to(log)
    for alias in ("hard.mcap", "soft.mcap"):
        with pytest.raises(UsageError):
            protect_inputs([log], [Output("--mcap-out", tmp_path / alias, kind="log")])


def test_outputs_inside_an_input_folder_or_on_its_sidecar(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    with pytest.raises(UsageError, match="overwrite the input"):
        protect_inputs([bag], [Output("--json", bag / "metadata.yaml")])
    with pytest.raises(UsageError):
        protect_inputs([bag], [Output("--plot", bag / "plots", kind="dir", names=("a.png",))])
    with pytest.raises(UsageError, match="replace the folder"):
        protect_inputs([bag / "metadata.yaml"], [Output("--out", bag, kind="log", folder=True)])
    log = tmp_path / "x.mcap"
    log.write_bytes(b"1")
    sidecar = tmp_path / "x.mcap.truth.json"
    sidecar.write_text("{}")
    with pytest.raises(UsageError, match="belongs to the input"):
        protect_inputs([log], [Output("--json", sidecar)])
    # an output log whose own sidecar would replace an input
    cfg = tmp_path / "y.mcap.truth.json"
    cfg.write_text("{}")
    with pytest.raises(UsageError):
        protect_inputs([cfg], [Output("--out", tmp_path / "y.mcap", kind="log", sidecars=(".truth.json",))])
    # a plot folder whose file names collide with an input
    png = tmp_path / "plots" / "trajectories.png"
    png.parent.mkdir()
    png.write_bytes(b"png")
    with pytest.raises(UsageError):
        protect_inputs([png], [Output("--plot", png.parent, kind="dir", names=("trajectories.png",))])
    # neighbours are fine
    protect_inputs([log, bag], [Output("--json", tmp_path / "x.mcap.json"), Output("--plot", tmp_path / "plots", kind="dir")])


def test_two_outputs_on_one_file(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="same file"):
        protect_inputs([], [Output("--json", tmp_path / "a"), Output("--yaml", tmp_path / "a")])


def test_unwritable_places_are_found_before_work(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="cannot write"):
        check_writable([Output("--json", Path("/proc/mavtool-test/out.json"))])
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(BadInput, match="is a file"):
        check_writable([Output("--plot", f, kind="dir")])
    with pytest.raises(BadInput, match="is a file"):
        check_writable([Output("--json", f / "sub" / "out.json")])
    d = tmp_path / "dir"
    d.mkdir()
    with pytest.raises(BadInput, match="is a folder"):
        check_writable([Output("--json", d)])
    with pytest.raises(BadInput, match="is a folder where a file"):
        check_writable([Output("--plot", tmp_path, kind="dir", names=("dir",))])
    if os.geteuid() != 0:  # root writes into read-only folders; /proc above covers it there
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        with pytest.raises(BadInput, match="cannot write"):
            check_writable([Output("--json", ro / "out.json")])
    before = _files(tmp_path)
    guard_outputs([f], [Output("--json", tmp_path / "new" / "deeper" / "out.json"), Output("--plot", tmp_path / "p", kind="dir")])
    assert _files(tmp_path) == before  # the check creates nothing


def test_transaction_commits_all_outputs_at_the_end(tmp_path: Path) -> None:
    with output_transaction():
        write_json(tmp_path / "a.json", {"x": 1})
        with atomic_path(tmp_path / "plots" / "p.png") as tmp:
            tmp.write_bytes(b"png")
        assert not (tmp_path / "a.json").exists()  # nothing appears before the command ends
    assert (tmp_path / "a.json").read_text() == '{\n  "x": 1\n}\n'
    assert (tmp_path / "plots" / "p.png").read_bytes() == b"png"
    assert _files(tmp_path) == {"a.json", "plots", "plots/p.png"}


def test_transaction_leaves_nothing_after_an_error(tmp_path: Path) -> None:
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), output_transaction():
            write_json(tmp_path / "a.json", {"x": 1})
            with atomic_write(tmp_path / "new" / "sub" / "b.txt") as fh:
                fh.write("b")
            make_dirs(tmp_path / "plots")
            raise exc
        assert _files(tmp_path) == set()


def test_failed_gate_still_writes_the_results(tmp_path: Path) -> None:
    with pytest.raises(GateFailed), output_transaction(commit_on=(GateFailed,)):
        write_json(tmp_path / "a.json", [1])
        raise GateFailed("ate too large")
    assert (tmp_path / "a.json").exists()


def test_log_writer_joins_the_transaction(tmp_path: Path) -> None:
    from mavtool.io.writer import LogWriter

    for fmt, name in (("mcap", "x.mcap"), ("ros1", "x.bag"), ("ros2", "xdir")):
        with pytest.raises(KeyboardInterrupt), output_transaction():
            with LogWriter(tmp_path / "out" / name, fmt) as w:  # type: ignore[arg-type]
                w.add_topic("/a", "std_msgs/msg/String")
                w.write("/a", 1, w.serialize("/a", __import__("rosbags.typesys.stores.ros2_humble", fromlist=["x"]).std_msgs__msg__String(data="x")))
            assert not (tmp_path / "out" / name).exists()  # closed, but moved only at commit
            raise KeyboardInterrupt
        assert _files(tmp_path) == set(), fmt
        with output_transaction():
            with LogWriter(tmp_path / name, fmt) as w:  # type: ignore[arg-type]
                w.add_topic("/a", "std_msgs/msg/String")
        assert {p.name for p in tmp_path.iterdir()} == {name}
        (tmp_path / name).unlink() if fmt != "ros2" else __import__("shutil").rmtree(tmp_path / name)


def test_a_folder_output_named_after_an_input_file(log: Path) -> None:
    with pytest.raises(UsageError, match="it needs a folder"):
        protect_inputs([log], [Output("--out", log, kind="dir", names=("imu.yaml",))])
