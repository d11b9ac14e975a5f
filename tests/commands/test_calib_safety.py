"""Issue 14 on ``mavtool allan``, ``calib-mocap``, ``sysid`` and ``info``: protected inputs, checked
parameters and options, non-text and broken inputs, degenerate data, outputs complete or absent.

Every failing case asserts the exit code, a single line on stderr naming the file (and key or
line), no traceback, no numpy RuntimeWarning, inputs byte-identical and no file left behind.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result

from mavtool.cli import cli

T0 = 1_700_000_000_000_000_000
LATIN1 = "gr\xfc\xdfe: 1\n".encode("latin-1")
BINARY = bytes(range(256)) * 4


# -- helpers ---------------------------------------------------------------------------------
def snapshot(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (path relative to it)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def run(root: Path, *args: object) -> Result:
    """Run ``mavtool ARGS`` in-process; nothing under ``root`` may change unless it succeeds."""
    before = snapshot(root)
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert "Traceback" not in r.output and "RuntimeWarning" not in r.output, r.output
    if r.exit_code != 0:
        assert snapshot(root) == before, "a failed command changed or left files"
    else:
        after = snapshot(root)
        assert {k: v for k, v in after.items() if k in before} == before, "an input changed"
    return r


def one_line(r: Result, code: int, *words: str) -> str:
    """The single stderr line of a run that ended with ``code``; it contains every word."""
    assert r.exit_code == code, (r.exit_code, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def imu_table(n: int = 4000, rate: float = 200.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (s) and (n, 6) white-noise accel / gyro samples of a stationary IMU."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    v = rng.standard_normal((n, 6)) * np.array([0.02] * 3 + [0.002] * 3) + np.array([0, 0, 9.81, 0, 0, 0])
    return t, v


def write_csv(path: Path, t: np.ndarray, v: np.ndarray, rows: Iterable[str] | None = None) -> Path:
    """A table of t, ax..gz (or the given raw rows) under the standard header."""
    body = rows if rows is not None else [f"{a:.6f}," + ",".join(f"{x:.9g}" for x in row) for a, row in zip(t, v, strict=True)]
    path.write_text("t,ax,ay,az,gx,gy,gz\n" + "\n".join(body) + "\n")
    return path


def imu_values(accel: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """(n, 37) float64 fields of sensor_msgs/Imu in definition order."""
    v = np.zeros((accel.shape[0], 37))
    v[:, 3] = 1.0
    v[:, 13:16] = gyro
    v[:, 25:28] = accel
    return v


def write_imu_log(path: Path, fmt: str = "mcap", n: int = 2000) -> Path:
    """A small log with a united /camera/imu topic (white noise, 200 Hz)."""
    from mavtool.io.writer import LogWriter

    _t, v = imu_table(n)
    stamps = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    with LogWriter(path, fmt) as w:  # type: ignore[arg-type]
        w.add_topic("/camera/imu", "sensor_msgs/msg/Imu")
        w.write_fixed_batch("/camera/imu", stamps, stamps, "imu", imu_values(v[:, :3], v[:, 3:]))
    return path


# -- fixtures --------------------------------------------------------------------------------
@pytest.fixture
def imu_csv(tmp_path: Path) -> Path:
    return write_csv(tmp_path / "imu.csv", *imu_table())


@pytest.fixture(scope="module")
def calib_src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mavtool.sim.calib_log import write_calib_mocap_log

    d = tmp_path_factory.mktemp("calib")
    write_calib_mocap_log(d / "calib.mcap", seed=1, duration=0.6)
    return d / "calib.mcap"


@pytest.fixture
def calib_log(calib_src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "calib.mcap"
    dst.write_bytes(calib_src.read_bytes())
    (tmp_path / "calib.mcap.truth.json").write_bytes((calib_src.parent / "calib.mcap.truth.json").read_bytes())
    return dst


@pytest.fixture(scope="module")
def sysid_src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mavtool.sim.sysid_log import write_sysid_log

    d = tmp_path_factory.mktemp("sysid")
    write_sysid_log(d / "sysid.mcap", seed=3, duration=30.0)
    return d / "sysid.mcap"


@pytest.fixture
def sysid_log(sysid_src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "sysid.mcap"
    dst.write_bytes(sysid_src.read_bytes())
    (tmp_path / "sysid.mcap.truth.json").write_bytes((sysid_src.parent / "sysid.mcap.truth.json").read_bytes())
    return dst


# -- 2. inputs are protected -----------------------------------------------------------------
def test_info_json_onto_the_log_is_refused(tmp_path: Path) -> None:
    log = write_imu_log(tmp_path / "imu.mcap")
    (tmp_path / "imu.mcap.truth.json").write_text("{}\n")
    one_line(run(tmp_path, "info", log, "--json", log), 2, "--json", "would overwrite the input")
    one_line(run(tmp_path, "info", log, "--json", tmp_path / "imu.mcap.truth.json"), 2, "belongs to the input")
    r = run(tmp_path, "info", log, "--json", tmp_path / "info.json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "info.json").read_text())["topics"][0]["name"] == "/camera/imu"


def test_info_json_inside_a_ros2_log_folder_is_refused(tmp_path: Path) -> None:
    log = write_imu_log(tmp_path / "bag", fmt="ros2")
    assert log.is_dir()
    one_line(run(tmp_path, "info", log, "--json", log / "summary.json"), 2, "would overwrite the input")


def test_allan_outputs_onto_inputs_are_refused(tmp_path: Path, imu_csv: Path) -> None:
    params = tmp_path / "allan.yaml"
    params.write_text("taus_per_decade: 8\n")
    one_line(run(tmp_path, "allan", imu_csv, "--json", imu_csv), 2, "--json", "input")
    one_line(run(tmp_path, "allan", imu_csv, "--yaml", params, "--params", params), 2, "--yaml", "input")
    one_line(run(tmp_path, "allan", imu_csv, "--out", imu_csv), 2, "--out", "input")
    one_line(run(tmp_path, "allan", imu_csv, "--json", tmp_path / "a.json", "--yaml", tmp_path / "a.json"), 2,
             "write the same file")
    # --out writes allan_accel.csv: an input of that name in the folder is protected
    d = tmp_path / "res"
    d.mkdir()
    named = write_csv(d / "allan_accel.csv", *imu_table())
    one_line(run(tmp_path, "allan", named, "--out", d), 2, "--out", "allan_accel.csv")
    # and the default --yaml OUT/imu.yaml
    imu_yaml = write_csv(d / "imu.yaml", *imu_table())
    one_line(run(tmp_path, "allan", imu_yaml, "--out", d), 2, "imu.yaml")


def test_calib_mocap_outputs_onto_inputs_are_refused(tmp_path: Path, calib_log: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("alpha: 0.02\n")
    tlp = tmp_path / "tlp.yaml"
    tlp.write_text("T_L_P: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--json", calib_log, "--quiet"), 2, "--json", "input")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--yaml", cfg, "--config", cfg, "--quiet"), 2, "--yaml", "input")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--json", tlp, "--pattern-in-landmark", tlp, "--quiet"), 2, "input")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--yaml", tmp_path / "calib.mcap.truth.json", "--quiet"), 2,
             "belongs to the input")
    d = tmp_path / "plots"
    d.mkdir()
    (d / "calib_mocap_floor.png").write_text("alpha: 0.02\n")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--config", d / "calib_mocap_floor.png", "--out", d, "--quiet"), 2,
             "calib_mocap_floor.png")


def test_sysid_outputs_onto_inputs_are_refused(tmp_path: Path, sysid_log: Path) -> None:
    cfg = tmp_path / "s.yaml"
    cfg.write_text("cutoff_hz: 6\n")
    one_line(run(tmp_path, "sysid", sysid_log, "--json", sysid_log), 2, "--json", "input")
    one_line(run(tmp_path, "sysid", sysid_log, "--params-yaml", cfg, "--config", cfg), 2, "--params-yaml", "input")
    one_line(run(tmp_path, "sysid", sysid_log, "--out", sysid_log), 2, "--out")
    one_line(run(tmp_path, "sysid", sysid_log, "--json", tmp_path / "sysid.mcap.truth.json"), 2, "belongs to the input")
    d = tmp_path / "out"
    d.mkdir()
    (d / "model_params.yaml").write_text("cutoff_hz: 6\n")
    one_line(run(tmp_path, "sysid", sysid_log, "--config", d / "model_params.yaml", "--out", d), 2, "model_params.yaml")


@pytest.mark.parametrize(
    ("command", "option"),
    [("allan", "--out"), ("calib-mocap", "--out"), ("sysid", "--out")],
)
def test_a_file_where_a_folder_is_needed_is_bad_output(tmp_path: Path, imu_csv: Path, command: str, option: str) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder\n")
    one_line(run(tmp_path, command, imu_csv, option, blocker), 3, "blocker", "is a file")


@pytest.mark.parametrize("command", ["info", "allan", "calib-mocap", "sysid"])
def test_a_folder_where_a_file_is_needed_is_bad_output(tmp_path: Path, imu_csv: Path, command: str) -> None:
    (tmp_path / "taken").mkdir()
    one_line(run(tmp_path, command, imu_csv, "--json", tmp_path / "taken"), 3, "taken", "is a folder")


# -- 1. parameters and numeric options -------------------------------------------------------
@pytest.mark.parametrize("value", ["0", "101", "-3"])
def test_allan_taus_per_decade_is_range_checked(tmp_path: Path, imu_csv: Path, value: str) -> None:
    one_line(run(tmp_path, "allan", imu_csv, "--taus-per-decade", value), 2, f"taus_per_decade = {value}",
             "[1, 100]", "--taus-per-decade")


@pytest.mark.parametrize(
    ("text", "key"),
    [("taus_per_decade: 0\n", "taus_per_decade"), ("gaps: bogus\n", "gaps"), ("combine: median\n", "combine"),
     ("max_tau_fraction: 0.6\n", "max_tau_fraction"), ("confidence: 1\n", "confidence"), ("gap_factor: 1\n", "gap_factor"),
     ("held_fraction: -0.1\n", "held_fraction"), ("fit: {slope_tol: .nan}\n", "fit.slope_tol"),
     ("fit: {min_fit_points: 0}\n", "fit.min_fit_points"), ("allan: {confidence: 1.5}\n", "allan.confidence"),
     ("allan: {fit: {white_read_tau_s: -1}}\n", "allan.fit.white_read_tau_s"), ("taus: 3\n", "taus"),
     ("taus_per_decade: abc\n", "taus_per_decade")],
)
def test_allan_params_file_names_file_and_key(tmp_path: Path, imu_csv: Path, text: str, key: str) -> None:
    p = tmp_path / "p.yaml"
    p.write_text(text)
    line = one_line(run(tmp_path, "allan", imu_csv, "--params", p), 2, str(p), f"{key} = ")
    assert line.startswith("mavtool: usage error:")


@pytest.mark.parametrize("value", ["nan", "0", "1.5", "inf", "-0.1"])
def test_calib_mocap_alpha_is_range_checked(tmp_path: Path, calib_log: Path, value: str) -> None:
    one_line(run(tmp_path, "calib-mocap", calib_log, "--alpha", value, "--quiet"), 2, "alpha = ", "(0, 1]", "--alpha")


@pytest.mark.parametrize(
    ("text", "key"),
    [("huber_k: -1\n", "huber_k"), ("floor_stride: 0\n", "floor_stride"), ("alpha: abc\n", "alpha"),
     ("max_mocap_gap_s: 0\n", "max_mocap_gap_s"), ("min_landmark_angle_deg: 90\n", "min_landmark_angle_deg"),
     ("floor_max_frames: 2.5\n", "floor_max_frames"), ("max_reprojection_px: .nan\n", "max_reprojection_px")],
)
def test_calib_mocap_config_names_file_and_key(tmp_path: Path, calib_log: Path, text: str, key: str) -> None:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    one_line(run(tmp_path, "calib-mocap", calib_log, "--config", p, "--quiet"), 2, str(p), f"{key} = ")


@pytest.mark.parametrize(
    ("pattern", "words"),
    [("chess:9x6:0.1", ["pattern = 'chess:9x6:0.1'", "--pattern"]), ("chessboard:9x6", ["expected chessboard:"]),
     ("chessboard:1x6:0.1", ["cols = 1", "[2, 1000]"]), ("chessboard:9x6:nan", ["square_m = nan"]),
     ("chessboard:9x6:-0.1", ["square_m = -0.1"]), ("charuco:6x4:0.04:0.05", ["marker_m", "smaller than the square"]),
     ("charuco:3x3:0.04:0.03", ["fewer than 6 inner corners"]), ("charuco:6x4:0.04:0.03:DICT_NOPE", ["dictionary"])],
)
def test_calib_mocap_pattern_is_checked(tmp_path: Path, calib_log: Path, pattern: str, words: list[str]) -> None:
    one_line(run(tmp_path, "calib-mocap", calib_log, "--pattern", pattern, "--quiet"), 2, *words)


def test_calib_mocap_landmark_options_are_one_line(tmp_path: Path, calib_log: Path) -> None:
    one_line(run(tmp_path, "calib-mocap", calib_log, "--landmark", "a,b", "--quiet"), 2, "--landmark", "three")
    one_line(run(tmp_path, "calib-mocap", calib_log, "--landmark", "a,b,c", "--landmark-body", "d", "--quiet"), 2, "not both")


@pytest.mark.parametrize(
    ("text", "key", "word"),
    [("grid_dt_s: 0\n", "grid_dt_s", "(0, 0.1]"), ("u_max: [0.2, 0.2, 1]\n", "u_max", "list of 4"),
     ("u_max: [0.2, 0.2, 1, -1]\n", "u_max[3]", "> 0"), ("u_max: [1.6, 0.2, 1, 1]\n", "u_max", "pi/2"),
     ("drag_cutoff_hz: 10\n", "drag_cutoff_hz", "cutoff_hz"), ("validation_fraction: 1\n", "validation_fraction", "(0, 1)"),
     ("cutoff_hz: 1.0e-300\n", "cutoff_hz", "[0.01, 1000]"), ("g: .inf\n", "g", "finite")],
)
def test_sysid_config_names_file_and_key(tmp_path: Path, sysid_log: Path, text: str, key: str, word: str) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    one_line(run(tmp_path, "sysid", sysid_log, "--config", p), 2, str(p), f"{key} = ", word)


def test_sysid_grid_that_does_not_fit_in_memory_is_refused(tmp_path: Path, sysid_log: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("grid_dt_s: 1.0e-12\n")
    one_line(run(tmp_path, "sysid", sysid_log, "--config", p), 2, "grid_dt_s = 1e-12", "of memory")


# -- 3. files that are not text, broken tables -----------------------------------------------
@pytest.mark.parametrize("content", [BINARY, LATIN1], ids=["binary", "latin1"])
@pytest.mark.parametrize(
    ("command", "option"),
    [("allan", "--params"), ("calib-mocap", "--config"), ("calib-mocap", "--pattern-in-landmark"), ("sysid", "--config")],
)
def test_config_files_that_are_not_text(tmp_path: Path, imu_csv: Path, calib_log: Path, sysid_log: Path,
                                        content: bytes, command: str, option: str) -> None:
    p = tmp_path / "cfg.yaml"
    p.write_bytes(content)
    log = {"allan": imu_csv, "calib-mocap": calib_log, "sysid": sysid_log}[command]
    one_line(run(tmp_path, command, log, option, p), 3, str(p), "not a UTF-8 text file")


@pytest.mark.parametrize("content", [BINARY, LATIN1, b"t,ax,ay,az,gx,gy,gz\n0,1,2,3,4,5,6\n0.1,\xff,2,3,4,5,6\n"],
                         ids=["binary", "latin1", "latin1-cell"])
def test_allan_csv_that_is_not_text(tmp_path: Path, content: bytes) -> None:
    p = tmp_path / "imu.csv"
    p.write_bytes(content)
    one_line(run(tmp_path, "allan", p), 3, str(p), "not a UTF-8 text file")


def _rows(n: int = 400) -> list[str]:
    t, v = imu_table(n)
    return [f"{a:.6f}," + ",".join(f"{x:.9g}" for x in row) for a, row in zip(t, v, strict=True)]


def _cell(rows: list[str], row: int, col: int, text: str) -> list[str]:
    """``rows`` with cell ``col`` of data row ``row`` replaced by ``text``."""
    cells = rows[row].split(",")
    cells[col] = text
    return [*rows[:row], ",".join(cells), *rows[row + 1:]]


@pytest.mark.parametrize(
    ("change", "words"),
    [(lambda r: _cell(r, 5, 2, "nan"), ["line 7", "ay", "NaN"]),
     (lambda r: _cell(r, 9, 4, "abc"), ["line 11", "'gx'", "'abc' is not a number"]),
     (lambda r: r[:20] + [r[22], r[21], r[20]] + r[23:], ["line 23", "time goes backwards"]),
     (lambda r: r[:30] + [",".join(r[30].split(",")[:5])] + r[31:], ["line 32", "5 cells"]),
     (lambda r: r[:3] + ["", "# comment"] + _cell(r, 3, 1, "inf")[3:], ["line 7", "ax", "inf"]),
     (lambda r: _cell(r, 2, 0, "1e300"), ["line 4", "not a finite stamp"]),
     (lambda r: [], ["no data rows"]),
     (lambda r: r[:2], ["only 2 samples", "too short"])],
    ids=["nan", "text-cell", "backwards", "short-row", "inf-after-comment", "huge-time", "header-only", "two-rows"],
)
def test_allan_csv_faults_name_the_line(tmp_path: Path, change: Any, words: list[str]) -> None:
    p = write_csv(tmp_path / "imu.csv", np.zeros(0), np.zeros((0, 6)), rows=change(_rows()))
    one_line(run(tmp_path, "allan", p), 3, str(p), *words)


def test_allan_npz_faults(tmp_path: Path) -> None:
    t, v = imu_table(400)
    p = tmp_path / "imu.npz"
    np.savez(p, t=np.where(np.arange(t.size) == 17, np.nan, t), accel=v[:, :3], gyro=v[:, 3:])
    one_line(run(tmp_path, "allan", p), 3, str(p), "row 17", "not a finite stamp")
    np.savez(p, t=t, accel=np.array([["a", "b", "c"]] * t.size), gyro=v[:, 3:])
    one_line(run(tmp_path, "allan", p), 3, str(p), "npz")
    p.write_bytes(BINARY)
    one_line(run(tmp_path, "allan", p), 3, str(p), "not a readable npz")


# -- 4. degenerate data ----------------------------------------------------------------------
def test_allan_log_too_short_for_any_tau(tmp_path: Path) -> None:
    log = write_imu_log(tmp_path / "short.mcap", n=6)
    one_line(run(tmp_path, "allan", log, "--no-progress"), 3, str(log), "too short")


def test_allan_constant_and_absurd_samples(tmp_path: Path) -> None:
    t, v = imu_table(2000)
    const = v.copy()
    const[:, :3] = [0.0, 0.0, 9.81]
    p = write_csv(tmp_path / "const.csv", t, const)
    one_line(run(tmp_path, "allan", p), 3, str(p), "accel", "all 2000 samples are equal")
    axis = v.copy()
    axis[:, 5] = 0.001  # gyro z stuck: its Allan deviation is zero
    p = write_csv(tmp_path / "axis.csv", t, axis)
    one_line(run(tmp_path, "allan", p), 3, str(p), "gyro z", "do not vary")
    big = v.copy()
    big[123, 1] = 1e300
    p = write_csv(tmp_path / "big.csv", t, big)
    one_line(run(tmp_path, "allan", p), 3, str(p), "accel sample 123", "not a measurement")


def test_allan_gap_is_a_warning_on_stderr_and_in_the_json(tmp_path: Path) -> None:
    t, v = imu_table(4000)
    t = np.where(np.arange(t.size) >= 2000, t + 3.0, t)  # a 3 s hole in the middle
    p = write_csv(tmp_path / "gap.csv", t, v)
    js = tmp_path / "a.json"
    r = run(tmp_path, "allan", p, "--json", js)
    assert r.exit_code == 0, r.output
    doc = json.loads(js.read_text())
    gap = [w for w in doc["warnings"] if "gap" in w]
    assert len(gap) == 2 and gap[0].startswith("accel: 1 gap(s)") and "2 gap-free segments" in gap[0]
    assert doc["accel"]["stamp_checks"]["n_gaps"] == 1
    warned = [ln for ln in r.stderr.splitlines() if ln.startswith("mavtool: warning:")]
    assert warned == [f"mavtool: warning: {w}" for w in doc["warnings"]]


def _rewrite(src: Path, dst: Path, topic: str, change: Any) -> Path:
    """Copy a log, passing the decoded messages of ``topic`` through ``change``."""
    from mavtool.io.log import open_log
    from mavtool.io.writer import LogWriter

    with open_log(src) as log, LogWriter(dst, "mcap") as w:
        for name, t in log.topics.items():
            w.add_topic(name, t.msgtype)
        for k, v in log.metadata().items():
            w.add_metadata(k, v)
        for m in log.messages():
            w.write(m.topic, m.log_time_ns, change(m.decode()) if m.topic == topic else m.raw)
    return dst


def test_calib_mocap_no_frame_with_the_pattern(tmp_path: Path, calib_src: Path) -> None:
    def blank(msg: Any) -> Any:
        msg.data = np.full_like(msg.data, 128)
        return msg

    bad = _rewrite(calib_src, tmp_path / "blank.mcap", "/camera/infra1/image_rect_raw", blank)
    one_line(run(tmp_path, "calib-mocap", bad, "--quiet", "--json", tmp_path / "c.json"), 3, str(bad),
             "no calibration pattern")


def test_calib_mocap_absurd_mocap_position(tmp_path: Path, calib_src: Path) -> None:
    for x in (1e7, 1e300):  # far beyond any mocap volume (the pose reader refuses the larger one itself)
        def far(msg: Any, x: float = x) -> Any:
            msg.pose.position.x = x
            return msg

        bad = _rewrite(calib_src, tmp_path / "far.mcap", "/vrpn_client_node/mav/pose", far)
        one_line(run(tmp_path, "calib-mocap", bad, "--quiet"), 3, str(bad), "/vrpn_client_node/mav/pose", "message index 0")
        bad.unlink()


def test_calib_mocap_metadata_pattern_is_bad_input(tmp_path: Path, calib_src: Path) -> None:
    from mavtool.calib.mocap import CALIB_META
    from mavtool.io.log import open_log
    from mavtool.io.writer import LogWriter

    dst = tmp_path / "meta.mcap"
    with open_log(calib_src) as log, LogWriter(dst, "mcap") as w:
        for name, t in log.topics.items():
            w.add_topic(name, t.msgtype)
        for k, v in log.metadata().items():
            if k == CALIB_META:
                meta = json.loads(v["json"])
                meta["pattern"] = "chessboard:1x6:0.03"
                v = {"json": json.dumps(meta)}
            w.add_metadata(k, v)
        for m in log.messages():
            w.write(m.topic, m.log_time_ns, m.raw)
    one_line(run(tmp_path, "calib-mocap", dst, "--quiet"), 3, str(dst), CALIB_META, "cols = 1")


def test_calib_mocap_few_frames_is_a_warning(tmp_path: Path, calib_log: Path) -> None:
    js = tmp_path / "c.json"
    r = run(tmp_path, "calib-mocap", calib_log, "--quiet", "--json", js)
    assert r.exit_code == 0, r.output
    doc = json.loads(js.read_text())
    assert doc["frames_used"] < 10
    assert doc["warnings"] == [f"{calib_log}: only {doc['frames_used']} of {doc['frames_total']} frames passed the checks "
                               "(fewer than 10): T_M_C and its spread rest on few measurements"]
    assert f"mavtool: warning: {doc['warnings'][0]}" in r.stderr.splitlines()


def _sysid_log(path: Path, cmd: Any, z: Any) -> Path:
    """A 20 s log: poses at 150 Hz with height z(t), cmd_vel at ~19 Hz from cmd(t) -> (x, y, z, wz)."""
    from mavtool.io import rosmsg as tr
    from mavtool.io.serialize import TYPESTORE
    from mavtool.io.writer import LogWriter

    T = TYPESTORE.types
    n = 3000
    t_ns = T0 + np.arange(n, dtype=np.int64) * 6_666_667
    ts = (t_ns - T0) * 1e-9
    with LogWriter(path) as w:
        w.add_topic("/bebop/cmd_vel", "geometry_msgs/msg/Twist")
        w.add_topic("/vrpn_client_node/bebop/pose", "geometry_msgs/msg/PoseStamped")
        poses = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        poses[:, 2, 3] = z(ts)
        w.write_fixed_batch("/vrpn_client_node/bebop/pose", t_ns, t_ns, "world", tr.pose_values(poses))
        v = T["geometry_msgs/msg/Vector3"]
        for i in range(0, n, 8):
            x, y, zc, wz = cmd(ts[i])
            w.write("/bebop/cmd_vel", int(t_ns[i]), T["geometry_msgs/msg/Twist"](
                linear=v(x=float(x), y=float(y), z=float(zc)), angular=v(x=0.0, y=0.0, z=float(wz))))
    return path


def test_sysid_response_against_the_command(tmp_path: Path) -> None:
    """Climbing while commanded down (z = 1 + 0.3 sin t under vz = sign(sin t)) fits a negative
    gain, which the model cannot take: bad input, one line."""
    log = _sysid_log(tmp_path / "vz.mcap", lambda t: (0.0, 0.0, np.sign(np.sin(t)), 0.0), lambda t: 1.0 + 0.3 * np.sin(t))
    one_line(run(tmp_path, "sysid", log, "--json", tmp_path / "s.json"), 3, str(log), "K_vz", "which the model does not take")


def test_sysid_with_all_zero_commands(tmp_path: Path) -> None:
    log = _sysid_log(tmp_path / "zero.mcap", lambda t: (0.0, 0.0, 0.0, 0.0), lambda t: 1.0 + 0.3 * np.sin(t))
    one_line(run(tmp_path, "sysid", log), 3, str(log), "commands are all zero")


def test_sysid_absurd_commands(tmp_path: Path) -> None:
    log = _sysid_log(tmp_path / "big.mcap", lambda t: (1e6, 0.0, 0.0, 0.0), lambda t: 1.0 + 0.3 * np.sin(t))
    one_line(run(tmp_path, "sysid", log), 3, str(log), "/bebop/cmd_vel", "normalised to [-1, 1]")


def test_sysid_held_out_part_too_short(tmp_path: Path, sysid_log: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("validation_fraction: 0.0001\n")
    one_line(run(tmp_path, "sysid", sysid_log, "--config", p), 3, str(sysid_log), "validation_fraction 0.0001", "to validate")


def test_sysid_repeated_pose_stamps_are_a_warning(sysid_src: Path) -> None:
    """A pose repeated at its stamp (a republished message) is dropped with a warning; the fit is the same."""
    from mavtool.calib.sysid import SysidParams, identify
    from mavtool.calib.sysid_read import read_sysid_inputs

    inp, _c, _b = read_sysid_inputs(sysid_src)
    ref = identify(inp, SysidParams(), str(sysid_src))
    k = 1000
    dup = dataclasses.replace(inp, t=np.insert(inp.t, k + 1, inp.t[k]),
                              p_W=np.insert(inp.p_W, k + 1, inp.p_W[k] + 0.01, axis=0),
                              R_W_B=np.insert(inp.R_W_B, k + 1, inp.R_W_B[k], axis=0))
    res = identify(dup, SysidParams(), str(sysid_src))
    assert res.warnings == ("1 poses repeat the stamp of the previous one: the first of each is used",)
    assert res.params == ref.params
    assert res.to_dict()["warnings"] == list(res.warnings)


# -- 5. outputs complete or absent -----------------------------------------------------------
def test_allan_outputs_are_all_or_nothing(tmp_path: Path, imu_csv: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mavtool.calib import allan_plot

    out, js = tmp_path / "out", tmp_path / "a.json"
    r = run(tmp_path, "allan", imu_csv, "--out", out, "--json", js)
    assert r.exit_code == 0, r.output
    from mavtool.commands.allan import OUT_FILES

    assert sorted(p.name for p in out.iterdir()) == sorted([*OUT_FILES, "imu.yaml"]) and js.is_file()
    out2, js2 = tmp_path / "out2", tmp_path / "b.json"
    real = allan_plot.plot_sensor
    calls: list[Path] = []

    def stop_on_second(path: Path, s: Any) -> None:
        calls.append(Path(path))
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(path, s)

    monkeypatch.setattr(allan_plot, "plot_sensor", stop_on_second)
    r = CliRunner().invoke(cli, ["allan", str(imu_csv), "--out", str(out2), "--json", str(js2)])
    assert r.exit_code == 130 and len(calls) == 2
    assert not out2.exists() and not js2.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_sysid_plot_folder_is_made_inside_the_transaction(tmp_path: Path, sysid_log: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from mavtool.calib import sysid_plots

    def interrupted(result: Any, out_dir: Path) -> list[Path]:
        from mavtool.io.output import make_dirs

        make_dirs(Path(out_dir) / "deeper")
        raise KeyboardInterrupt

    monkeypatch.setattr(sysid_plots, "plot_sysid", interrupted)
    out, js = tmp_path / "new" / "out", tmp_path / "s.json"
    r = CliRunner().invoke(cli, ["sysid", str(sysid_log), "--out", str(out), "--json", str(js)])
    assert r.exit_code == 130
    assert not (tmp_path / "new").exists() and not js.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sysid.mcap", "sysid.mcap.truth.json"]


def test_plot_writers_make_their_folders_inside_the_transaction(tmp_path: Path, calib_src: Path) -> None:
    """The plot writers create ``--out`` through the transaction: an interrupt leaves no folder, no file."""
    from mavtool.calib.mocap_calibrate import calibrate_mocap
    from mavtool.calib.mocap_plots import plot_calibration
    from mavtool.calib.sysid import SysidResult
    from mavtool.calib.sysid_plots import plot_sysid
    from mavtool.io.output import output_transaction

    t = np.linspace(0.0, 5.0, 50)
    trace = {k: np.sin(t + i) for i, k in enumerate(("vz", "phi", "theta", "v_fwd", "v_left"))}
    fake = SysidResult({}, {}, {}, {k: {"r2": 0.9, "rmse": 0.1} for k in trace}, 10, 50, t, trace, trace)
    calib = calibrate_mocap(calib_src, depth_topic="none")
    for plot, result in ((plot_sysid, fake), (plot_calibration, calib)):
        out = tmp_path / "a" / "b"
        with pytest.raises(KeyboardInterrupt), output_transaction():
            written = plot(result, out)  # type: ignore[operator]
            assert written and all(p.parent == out for p in written)
            raise KeyboardInterrupt
        assert list(tmp_path.iterdir()) == []
        with output_transaction():
            written = plot(result, out)  # type: ignore[operator]
        assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)
        for p in written:
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        for p in written:
            p.unlink()
        out.rmdir()
        out.parent.rmdir()
