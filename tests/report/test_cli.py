"""``mavtool report`` end to end on small IMU tables (allan): exit codes, gates on stderr and in
junit.xml, failed tasks and the cache (the runners: tests/report/test_runner.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.calib.allan_analysis import allan_from_path
from mavtool.calib.allan_report import result_to_json
from mavtool.cli import cli

NOISE = {"still0": 0.02, "still1": 0.03, "still2": 0.04}


def imu_csv(path: Path, sigma: float, seed: int, n: int = 4000) -> Path:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 200.0
    a = rng.normal(0, sigma, (n, 3)) + [0, 0, 9.81]
    g = rng.normal(0, sigma / 10, (n, 3))
    np.savetxt(path, np.column_stack([t, a, g]), delimiter=",", header="t,ax,ay,az,gx,gy,gz", comments="", fmt="%.9f")
    return path


@pytest.fixture()
def setup(tmp_path: Path) -> Path:
    for k, (name, sigma) in enumerate(NOISE.items()):
        imu_csv(tmp_path / f"{name}.csv", sigma, k)
    (tmp_path / "report.yaml").write_text(
        "datasets: {" + ", ".join(f"{n}: {n}.csv" for n in NOISE) + "}\n"
        "evaluations: {allan: {params: {taus_per_decade: 4}}}\n"
        "gates: ['allan.still0.kalibr.accelerometer_noise_density > 1']\n")
    return tmp_path


def run(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(cli, ["report", *args])
    return res.exit_code, res.stdout, res.stderr


def test_usage_errors(setup: Path) -> None:
    out = str(setup / "out")
    assert run("--out", out)[0] == 2
    assert run(str(setup / "report.yaml"), "--rpg", str(setup), "--out", out)[0] == 2
    code, _, err = run(str(setup / "report.yaml"), "--out", out, "--fail-if", "allan.still0 > 1", "--no-cache")
    assert code == 2 and "--fail-if" in err
    code, _, err = run(str(setup / "report.yaml"), "--out", out, "--scheduler", "cluster:8786")
    assert code == 2 and "tcp://HOST:8786" in err


def test_results_equal_the_library_and_a_failed_gate_exits_1(setup: Path) -> None:
    gate = "allan.still2.kalibr.accelerometer_noise_density:max > 0.001"
    code, out, err = run(str(setup / "report.yaml"), "--out", str(setup / "out"), "--no-cache", "--workers", "1",
                         "--fail-if", gate, "--json", str(setup / "s.json"))
    assert code == 1
    assert f"mavtool: gate failed: {gate.split(' ')[0]}" in err and "1 of 2 gates failed" in err
    text = (setup / "out" / "summary.json").read_text()
    assert (setup / "s.json").read_text() == text and str(setup) not in text
    doc = json.loads(text)
    for t in doc["tasks"]:  # the number of `mavtool allan --json` on the same file and parameters
        from mavtool.calib.allan_analysis import AllanParams

        lib = result_to_json(allan_from_path(setup / f"{t['dataset']}.csv", params=AllanParams(taus_per_decade=4)))
        assert t["result"]["kalibr"] == json.loads(json.dumps(lib["kalibr"]))
    junit = (setup / "out" / "junit.xml").read_text()
    assert junit.count("<testcase") == 2 and junit.count("<failure") == 1
    assert "aggregates over trials" in out and "gates" in out


def test_failed_task_reported_and_exit_3_only_if_all_fail(setup: Path) -> None:
    (setup / "still1.csv").write_text("time,foo\n1,2\n")
    code, out, _ = run(str(setup / "report.yaml"), "--out", str(setup / "o1"), "--no-cache", "--workers", "1")
    assert code == 0
    doc = json.loads((setup / "o1" / "summary.json").read_text())
    assert [t["status"] for t in doc["tasks"]] == ["ok", "failed", "ok"]
    assert doc["tasks"][1]["error"].startswith("still1.csv") and "failed tasks" in out
    for name in ("still0", "still2"):
        (setup / f"{name}.csv").write_text("time,foo\n1,2\n")
    code, _, err = run(str(setup / "report.yaml"), "--out", str(setup / "o2"), "--no-cache", "--workers", "1")
    assert code == 3 and "every task failed (3)" in err
    assert (setup / "o2" / "summary.json").exists()


def test_rerun_recomputes_only_the_changed_log(setup: Path) -> None:
    args = [str(setup / "report.yaml"), "--out", str(setup / "out"), "--cache", str(setup / "cache"), "--workers", "1"]

    def flags() -> list[bool]:
        assert run(*args)[0] == 0
        return [t["cached"] for t in json.loads((setup / "out" / "summary.json").read_text())["tasks"]]

    assert flags() == [False, False, False]
    imu_csv(setup / "still1.csv", 0.05, 9)
    assert flags() == [True, False, True]


def test_sysid_task_equals_mavtool_sysid(tmp_path: Path) -> None:
    """A library evaluation besides allan: the report's sysid result is `mavtool sysid --json` on the same log."""
    from tests.calib.test_sysid_flight import flight_log

    log, _ = flight_log(tmp_path / "flight.mcap", ("phi",), 41, excite_s=6.0)
    (tmp_path / "r.yaml").write_text("datasets: {F1: flight.mcap}\nevaluations: {sysid: {}}\n"
                                     "gates: ['sysid.F1.params.K_phi:n < 1']\n")
    code, _, err = run(str(tmp_path / "r.yaml"), "--out", str(tmp_path / "out"), "--no-cache", "--workers", "1")
    assert code == 0, err
    (task,) = json.loads((tmp_path / "out" / "summary.json").read_text())["tasks"]
    res = CliRunner().invoke(cli, ["sysid", str(log), "--json", str(tmp_path / "s.json")])
    assert res.exit_code == 0, res.output
    ref = json.loads((tmp_path / "s.json").read_text())
    for key in ("params", "ci95", "delay_s", "validation", "samples", "model", "reasons"):
        assert task["result"][key] == ref[key], key
    assert task["result"]["logs"] == [{**e, "path": "flight.mcap"} for e in ref["logs"]]  # no folder in the report
