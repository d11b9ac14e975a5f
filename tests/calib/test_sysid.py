"""Platform identification (mavtool sysid): conventions, first-order fits, CLI on synthetic flights.

Truth: the synthetic log flies the vehicle model (mavtool.vehicle.dynamics) with Table A-3 values
changed per test, so a fit that just returned the table would fail.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.calib.sysid_fit import first_order_response, fit_first_order, zoh
from mavtool.cli import cli
from mavtool.plan.params import load_plan_params
from mavtool.sim.sysid_log import write_sysid_log
from mavtool.vehicle.params import TABLE_A3, BebopParams


def test_first_order_step_response_closed_form() -> None:
    dt, K, tau = 0.001, 1.3, 0.25
    u = np.ones(3000)
    y = first_order_response(u, 0.0, K, tau, dt)
    t = np.arange(3000) * dt
    np.testing.assert_allclose(y, K * (1 - np.exp(-t / tau)), atol=1e-12)
    # zero-order hold of commands from their stamps on
    np.testing.assert_allclose(zoh(np.array([0.0, 1.0]), np.array([2.0, 3.0]), np.array([-0.1, 0.5, 1.0, 7.0])), [0, 2, 3, 3])


def test_fit_first_order_recovers_parameters() -> None:
    rng = np.random.default_rng(1)
    dt = 0.001
    t = np.arange(0, 30, dt)
    u = np.repeat(rng.uniform(-0.2, 0.2, 30), 1000)
    y = first_order_response(u, 0.0, 0.9, 0.31, dt)
    tm = t[::7]
    fit = fit_first_order(t, u, tm, y[::7] + 1e-4 * rng.standard_normal(len(tm)))
    np.testing.assert_allclose(fit.values, [0.9, 0.31], rtol=2e-3)
    assert np.all(fit.ci95 > 0) and np.all(np.abs(fit.values - [0.9, 0.31]) < 3 * fit.ci95)


def _perturbed(seed: int) -> BebopParams:
    rng = np.random.default_rng(seed)
    base = BebopParams()
    return dataclasses.replace(base, **{f: getattr(base, f) * rng.uniform(0.85, 1.15) for f in TABLE_A3.values()})


@pytest.mark.parametrize("seed", [3])
def test_cli_recovers_parameters_within_3_percent(tmp_path: Path, seed: int) -> None:
    model = _perturbed(seed)
    log = tmp_path / "sysid.mcap"
    truth = write_sysid_log(log, seed=seed, duration=60.0, model=model)
    js, ym = tmp_path / "s.json", tmp_path / "model.yaml"
    res = CliRunner().invoke(cli, ["sysid", str(log), "--json", str(js), "--params-yaml", str(ym), "--out", str(tmp_path / "plots")])
    assert res.exit_code == 0, res.output
    assert "K_vz" in res.output and "Table A-3" in res.output
    d = json.loads(js.read_text())
    for k, v in truth["params"].items():
        assert d["params"][k] == pytest.approx(v, rel=0.03), k
        assert d["ci95"][k] > 0 and d["identified"][k] is True
    # this generator flies no latency and no yaw-rate lag: delays near 0, K_wz = 1, tau_wz at its fit bound
    for ch in ("vz", "phi", "theta", "wz"):
        assert d["validation"][ch]["r2"] > 0.9, ch
        assert abs(d["delay_s"][ch]) < 0.005, ch
    assert d["params"]["K_wz"] == pytest.approx(1.0, rel=0.03)
    assert d["params"]["tau_wz"] is None and "fit bound" in d["reasons"]["tau_wz"]
    loaded = load_plan_params(ym).model
    assert loaded.k_phi == pytest.approx(d["params"]["K_phi"]) and loaded.a_y == pytest.approx(d["params"]["A_y"])
    assert load_plan_params(tmp_path / "plots" / "model_params.yaml").model == loaded
    assert (tmp_path / "plots" / "sysid_validation.png").stat().st_size > 0


def test_commands_without_motion_exit_3(tmp_path: Path) -> None:
    from mavtool.io import rosmsg as tr
    from mavtool.io.serialize import TYPESTORE
    from mavtool.io.writer import LogWriter

    log = tmp_path / "still.mcap"
    T = TYPESTORE.types
    n = 3000
    t_ns = 10**18 + np.arange(n, dtype=np.int64) * 6_666_667
    with LogWriter(log) as w:
        w.add_topic("/bebop/cmd_vel", "geometry_msgs/msg/Twist")
        w.add_topic("/vrpn_client_node/bebop/pose", "geometry_msgs/msg/PoseStamped")
        poses = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        poses[:, 2, 3] = 1.0
        w.write_fixed_batch("/vrpn_client_node/bebop/pose", t_ns, t_ns, "world", tr.pose_values(poses))
        for i in range(0, n, 8):
            v = T["geometry_msgs/msg/Vector3"]
            w.write("/bebop/cmd_vel", int(t_ns[i]), T["geometry_msgs/msg/Twist"](linear=v(x=0.3, y=0.0, z=0.1), angular=v(x=0.0, y=0.0, z=0.0)))

    res = CliRunner().invoke(cli, ["sysid", str(log)])
    assert res.exit_code == 3, res.output
    lines: Any = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "commands without motion" in lines[0] and str(log) in lines[0]


def _pose_only_log(path: Path, extra_twists: tuple[str, ...] = ()) -> Path:
    from mavtool.io import rosmsg as tr
    from mavtool.io.serialize import TYPESTORE
    from mavtool.io.writer import LogWriter

    T = TYPESTORE.types
    n = 200
    t_ns = 10**18 + np.arange(n, dtype=np.int64) * 6_666_667
    with LogWriter(path) as w:
        w.add_topic("/vrpn_client_node/bebop/pose", "geometry_msgs/msg/PoseStamped")
        w.write_fixed_batch("/vrpn_client_node/bebop/pose", t_ns, t_ns, "world", tr.pose_values(np.broadcast_to(np.eye(4), (n, 4, 4)).copy()))
        v = T["geometry_msgs/msg/Vector3"]
        for topic in extra_twists:
            w.add_topic(topic, "geometry_msgs/msg/Twist")
            w.write(topic, int(t_ns[0]), T["geometry_msgs/msg/Twist"](linear=v(x=0.0, y=0.0, z=0.0), angular=v(x=0.0, y=0.0, z=0.0)))
    return path


def test_missing_or_ambiguous_command_topic_hints_at_the_parameter(tmp_path: Path) -> None:
    """The library names its parameter (cmd_topic=); the command line spells it as its option (--cmd-topic)."""
    from mavtool.calib.sysid_read import read_sysid_inputs
    from mavtool.errors import BadInput

    none = _pose_only_log(tmp_path / "none.mcap")
    with pytest.raises(BadInput) as err:
        read_sysid_inputs(none)
    assert err.value.hint == "give {cmd_topic}" and "cmd_topic=" in str(err.value) and "--" not in str(err.value)
    res = CliRunner().invoke(cli, ["sysid", str(none)])
    assert res.exit_code == 3 and "give --cmd-topic" in res.output, res.output
    two = _pose_only_log(tmp_path / "two.mcap", ("/a/cmd_vel", "/b/cmd_vel"))
    res = CliRunner().invoke(cli, ["sysid", str(two)])
    assert res.exit_code == 3 and "/a/cmd_vel" in res.output and "choose one with --cmd-topic" in res.output, res.output
