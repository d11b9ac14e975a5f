"""``mavtool vio`` end to end on a short synthetic log, and its usage and bad-input exits."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from mavtool.cli import cli


def run_cli(args: list[str]) -> tuple[int, str, str]:
    res = CliRunner().invoke(cli, ["vio", *args], catch_exceptions=False)
    return res.exit_code, res.stdout, res.stderr


def test_missing_log_is_bad_input_in_one_line(tmp_path: Path) -> None:
    code, out, err = run_cli([str(tmp_path / "nope.mcap"), "--out", str(tmp_path / "est.txt")])
    assert code == 3 and out == ""
    assert err.strip().splitlines() == [f"mavtool: error: {tmp_path / 'nope.mcap'}: LOG: no such file or folder"]
    assert list(tmp_path.iterdir()) == []


def test_usage_errors_come_before_the_log_is_read(tmp_path: Path) -> None:
    log = tmp_path / "not_a_log.mcap"
    log.write_bytes(b"not read: every case below stops before the log is opened")
    code, _, err = run_cli([str(log), "--set", "filter.no_such_key=3"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "filter.no_such_key" in err and "not a parameter of FilterParams" in err
    code, _, err = run_cli([str(log), "--set", "filter.max_clones=1"])
    assert code == 2 and "filter.max_clones = 1: must be in [3, 60]" in err
    code, _, err = run_cli([str(log), "--fail-ate", "0.1"])
    assert code == 2 and err.strip() == "mavtool: usage error: --fail-ate needs --eval GT (a ground truth to evaluate against)"
    code, _, err = run_cli([str(log), "--out", str(log)])
    assert code == 2 and "would overwrite the input" in err
    cfg = tmp_path / "vio.yaml"
    cfg.write_text("filter:\n  min_track: 20\n  max_clones: 10\n")
    code, _, err = run_cli([str(log), "--config", str(cfg)])
    assert code == 2 and "min_track" in err and str(cfg) in err
