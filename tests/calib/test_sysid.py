"""Platform identification (mavtool sysid): the delayed first-order loop, CLI on synthetic flights.

Truth: the synthetic log flies the vehicle model (mavtool.vehicle.dynamics) with Table A-3 values
changed per test, so a fit that just returned the table would fail.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.calib.sysid_delay import Segment, fit_delayed, simulate
from mavtool.calib.sysid_windows import held_input
from mavtool.cli import cli
from mavtool.plan.params import load_plan_params
from mavtool.sim.sysid_log import write_sysid_log
from mavtool.vehicle.params import TABLE_A3, BebopParams


def _closed_form(t_sw: np.ndarray, vals: np.ndarray, y0: float, K: float, tau: float, t: np.ndarray) -> np.ndarray:
    """Exact response of tau y' = K u - y to u = vals[i] on [t_sw[i], t_sw[i+1]) (0 before t_sw[0]) from y(0) = y0."""
    s = np.concatenate([[0.0], t_sw])
    v = np.concatenate([[0.0], vals])
    y_sw = np.empty(len(s))
    y_sw[0] = y0
    for i in range(1, len(s)):  # one step per switch
        y_sw[i] = v[i - 1] * K + (y_sw[i - 1] - v[i - 1] * K) * math.exp(-(s[i] - s[i - 1]) / tau)
    j = np.searchsorted(s, t, side="right") - 1
    return v[j] * K + (y_sw[j] - v[j] * K) * np.exp(-(t - s[j]) / tau)


def test_delayed_first_order_simulation_is_the_closed_form() -> None:
    """Levels and interval means of the simulated loop equal the exact response with the command
    shifted by a delay that is no multiple of the grid step."""
    K, tau, d, y0 = 1.3, 0.25, 0.0437, 0.4
    t_cmd = np.array([0.5, 0.9, 1.3])
    u = np.array([2.0, -1.0, 0.5])
    inp = held_input(t_cmd, u, 0.45)  # the last command times out at 1.75 s: hover (0) after
    t = np.linspace(0.0, 3.0, 301)
    exact = _closed_form(np.append(t_cmd, 1.75) + d, np.append(u, 0.0), y0, K, tau, t)
    lvl = Segment(inp, 0.0, 3.0, y0, t, t, np.zeros_like(t))
    np.testing.assert_allclose(simulate(lvl, K, tau, d, 0.001), exact, atol=2e-5)
    # interval means: the mean of the exact response over [t_i, t_i+1] (fine trapezoid of the closed form)
    tf = np.linspace(0.0, 3.0, 300001)
    Y = np.concatenate([[0.0], np.cumsum(np.diff(tf) * 0.5 * (_closed_form(np.append(t_cmd, 1.75) + d, np.append(u, 0.0), y0, K, tau, tf)[1:]
                                                                + _closed_form(np.append(t_cmd, 1.75) + d, np.append(u, 0.0), y0, K, tau, tf)[:-1]))])
    mean = (np.interp(t[1:], tf, Y) - np.interp(t[:-1], tf, Y)) / np.diff(t)
    rate = Segment(inp, 0.0, 3.0, y0, t[:-1], t[1:], np.zeros(len(t) - 1))
    # a cell with a switch is driven by its mean input: its integral is off by at most K |du| dt^2 / 2,
    # i.e. 2e-4 of the mean over a 10 ms interval for |du| = 3 and dt = 1 ms
    np.testing.assert_allclose(simulate(rate, K, tau, d, 0.001), mean, atol=K * 3.0 * 0.001**2 / 2 / 0.01)


def test_fit_delayed_recovers_gain_time_constant_and_delay() -> None:
    rng = np.random.default_rng(1)
    K, tau, d = 0.9, 0.31, 0.0637
    t_cmd = np.arange(0.0, 12.0, 1 / 15)
    u = np.repeat(np.where(rng.random(40) < 0.5, -0.2, 0.2), 5)[: len(t_cmd)]
    inp = held_input(t_cmd, u, 0.2)
    segs = []
    for a, b in ((0.0, 5.0), (5.5, 12.2)):  # two windows, each from its own measured start
        t = np.arange(a, b, 1 / 120)
        y = _closed_form(np.append(t_cmd, t_cmd[-1] + 0.2) + d, np.append(u, 0.0), 0.0, K, tau, t)
        segs.append(Segment(inp, a, b, float(y[0]), t, t, y + 1e-4 * rng.standard_normal(len(t))))
    fit = fit_delayed(segs, 0.001, 0.5)
    np.testing.assert_allclose(fit.values, [K, tau, d], rtol=3e-3)
    assert np.all(fit.ci95 > 0) and np.all(np.abs(fit.values - [K, tau, d]) < 4 * fit.ci95 + 1e-4)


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
