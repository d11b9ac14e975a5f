"""mavtool sysid on the command line: several logs, --validate, the command scaling, the JSON and YAML."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.plan.params import load_plan_params
from tests.calib.test_sysid_flight import Flight, flight_log, write_flight

KEYS = {"params", "ci95", "validation", "fit_rms", "samples", "model", "warnings", "identified", "reasons", "delay_s",
        "command_scaling"}


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict[str, Any]]]:
    d = tmp_path_factory.mktemp("cli_flights")
    spec = {"phi_a": ("phi", 41), "phi_b": ("phi", 42), "vz_a": ("vz", 43), "vz_b": ("vz", 44)}
    return {k: flight_log(d / f"{k}.mcap", (ch,), seed, excite_s=6.0) for k, (ch, seed) in spec.items()}


def test_several_logs_with_validation_logs(logs: Any, tmp_path: Path) -> None:
    js, ym = tmp_path / "s.json", tmp_path / "m.yaml"
    argv = ["sysid", str(logs["phi_a"][0]), str(logs["vz_a"][0]), "--validate", str(logs["phi_b"][0]),
            "--validate", str(logs["vz_b"][0]), "--json", str(js), "--params-yaml", str(ym)]
    r = CliRunner().invoke(cli, argv)
    assert r.exit_code == 0, r.output
    assert "not identified" in r.output and "command 1 = 12 deg tilt, 1 m/s, 90 deg/s" in r.output
    assert "the --validate logs" in r.output
    d = json.loads(js.read_text())
    assert set(d) >= KEYS
    truth = logs["phi_a"][1]
    for k in ("K_phi", "tau_phi", "K_vz", "tau_vz"):
        assert d["params"][k] == pytest.approx(truth[k], rel=0.03), k
        assert d["identified"][k] is True and k not in d["reasons"]
    for c in ("phi", "vz"):
        assert d["delay_s"][c] == pytest.approx(0.06, abs=0.01)
    assert d["delay_s"]["theta"] is None and d["delay_s"]["wz"] is None and set(d["delay_s"]) == {"vz", "phi", "theta", "wz"}
    assert d["params"]["K_theta"] is None and d["reasons"]["K_theta"] == "no excitation in any log"
    assert set(d["validation"]) == {"phi", "vz"}
    for v in d["validation"].values():
        assert set(v) == {"r2", "rmse"} and v["r2"] >= 0.9
    assert d["command_scaling"]["max_tilt_deg"] == pytest.approx(12.0) and d["command_scaling"]["max_vz"] == 1.0
    text = ym.read_text()
    assert "# not identified (plan keeps its defaults): k_theta, tau_theta, a_x, delay_theta, delay_wz" in text
    model = load_plan_params(ym).model
    assert model.k_phi == pytest.approx(d["params"]["K_phi"]) and model.delay_vz == pytest.approx(d["delay_s"]["vz"])
    assert model.k_theta == 1.0167 and model.delay_theta == 0.0  # not identified: the planner's defaults


def test_command_scaling_is_applied_and_echoed(tmp_path: Path) -> None:
    """Flown with bebop_autonomy's max tilt at 10 deg: --max-tilt-deg 10 gives the gain; the planner's 12 deg scales it by 10/12."""
    tilt = math.radians(10.0)
    p, truth = flight_log(tmp_path / "roll10.mcap", ("phi",), 51, u_max=(tilt, tilt, 1.0, math.radians(90.0)), excite_s=6.0)
    js = tmp_path / "s.json"
    r = CliRunner().invoke(cli, ["sysid", str(p), "--max-tilt-deg", "10", "--json", str(js)])
    assert r.exit_code == 0, r.output
    assert "command 1 = 10 deg tilt" in r.output
    d = json.loads(js.read_text())
    assert d["command_scaling"]["max_tilt_deg"] == pytest.approx(10.0)
    assert d["params"]["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    r12 = CliRunner().invoke(cli, ["sysid", str(p), "--json", str(js)])
    assert r12.exit_code == 0, r12.output
    assert json.loads(js.read_text())["params"]["K_phi"] == pytest.approx(truth["K_phi"] * 10 / 12, rel=0.01)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"u_max: [{tilt}, {tilt}, 1.0, {math.radians(90.0)}]\n")
    rc = CliRunner().invoke(cli, ["sysid", str(p), "--config", str(cfg), "--json", str(js)])
    assert rc.exit_code == 0 and json.loads(js.read_text())["command_scaling"]["max_tilt_deg"] == pytest.approx(10.0)


@pytest.mark.parametrize("opt", [("--max-tilt-deg", "120"), ("--max-tilt-deg", "0"), ("--max-tilt-deg", "35.5"),
                                 ("--max-vz", "7"), ("--max-vz", "-1"), ("--max-yaw-rate-deg", "400"),
                                 ("--max-yaw-rate-deg", "0")])
def test_command_scaling_outside_its_physical_range_is_a_usage_error(logs: Any, opt: tuple[str, str]) -> None:
    r = CliRunner().invoke(cli, ["sysid", str(logs["phi_a"][0]), *opt])
    assert r.exit_code == 2, r.output
    assert opt[0] in r.output


def test_u_max_in_degrees_by_mistake_is_refused(logs: Any, tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("u_max: [10, 10, 1, 90]\n")  # degrees where radians are meant
    r = CliRunner().invoke(cli, ["sysid", str(logs["phi_a"][0]), "--config", str(cfg)])
    assert r.exit_code == 2 and "u_max" in r.output, r.output
    cfg.write_text("u_max: [0.7, 0.7, 1, 1.5]\n")  # 40 deg: beyond the 35 deg range
    r = CliRunner().invoke(cli, ["sysid", str(logs["phi_a"][0]), "--config", str(cfg)])
    assert r.exit_code == 2 and "35 deg" in r.output, r.output


def test_help_says_what_a_command_of_1_means() -> None:
    r = CliRunner().invoke(cli, ["sysid", "--help"])
    text = " ".join(r.output.split())
    for word in ("--max-tilt-deg", "--max-vz", "--max-yaw-rate-deg", "PilotingSettingsMaxTiltCurrent", "linear.z = 1",
                 "angular.z = 1", "--validate", "cmd_vel_timeout", "not identified"):
        assert word in text, word


def test_no_channel_to_fit_exits_3(tmp_path: Path) -> None:
    """Motion, but every command constant: no channel is excited, nothing can be fitted."""
    n = 1500
    t = np.arange(n) / 120.0
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    T[:, 2, 3] = 1.0 + 0.2 * np.sin(t)
    t_cmd = np.arange(0.5, 12.0, 1 / 15)
    cmd = np.tile([0.3, 0.0, 0.1, 0.0], (len(t_cmd), 1))
    p = write_flight(tmp_path / "const.mcap", Flight(t_cmd, cmd, t, np.zeros((n, 10)), T))
    r = CliRunner().invoke(cli, ["sysid", str(p)])
    assert r.exit_code == 3, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(p) in lines[0] and "nothing to identify" in lines[0]
