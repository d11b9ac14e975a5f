"""mavtool sysid's rules on flights with the real structure (one channel per log, hover with braking
after the commands, 60 ms input delay): test-local flights of tests/calib/test_sysid_flight.py."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtool.calib.sysid import LogIn, SysidParams, SysidResult, identify_logs
from mavtool.calib.sysid_read import read_sysid_inputs
from tests.calib.test_sysid_flight import TIMEOUT, flight_log

EXCITE = 6.0


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict[str, Any]]]:
    d = tmp_path_factory.mktemp("flights")
    spec = {"phi_a": (("phi",), 21, 0.25), "phi_b": (("phi",), 22, 0.25), "vz_a": (("vz",), 23, 0.25),
            "phi_brake": (("phi",), 25, 1.0)}
    return {k: flight_log(d / f"{k}.mcap", ch, seed, excite_s=EXCITE, brake=brake) for k, (ch, seed, brake) in spec.items()}


def _log(flights: dict[str, tuple[Path, dict[str, Any]]], name: str, u_max: Any = None) -> LogIn:
    p = flights[name][0]
    inp = read_sysid_inputs(p, u_max=u_max) if u_max is not None else read_sysid_inputs(p)
    return LogIn(inp[0], str(p), inp[2])


def _fit(flights: dict[str, tuple[Path, dict[str, Any]]], names: tuple[str, ...], val: tuple[str, ...] = (), **kw: Any) -> SysidResult:
    return identify_logs([_log(flights, n) for n in names], [_log(flights, n) for n in val], SysidParams(**kw))


def test_delay_is_estimated_and_not_folded_into_tau(flights: Any) -> None:
    truth = flights["phi_a"][1]
    r = _fit(flights, ("phi_a",))
    assert r.delay_s["phi"] == pytest.approx(0.06, abs=0.002)
    assert 0 < r.ci95["delay_phi"] < 0.005 and r.identified["delay_phi"]
    assert r.params["tau_phi"] == pytest.approx(truth["tau_phi"], rel=0.01)
    assert r.params["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    # without room for a delay the latency goes into the time constant (what the delay parameter prevents)
    r0 = _fit(flights, ("phi_a",), max_delay_s=0.001)
    assert r0.params["tau_phi"] is None or r0.params["tau_phi"] > 1.15 * truth["tau_phi"]


def test_the_hover_after_the_stream_is_not_in_the_fit(flights: Any) -> None:
    """Only poses in the commanded span (first command .. last command + timeout) are fitted,
    so the braking of the hover (strong here) does not bias the loop."""
    from mavtool.calib.sysid_logs import prepare_log

    p, truth = flights["phi_brake"]
    inp = read_sysid_inputs(p)[0]
    rel_cmd = inp.t_cmd - inp.t[0]
    t = inp.t - inp.t[0]
    n_span = int(np.sum((t >= rel_cmd[0]) & (t <= rel_cmd[-1] + TIMEOUT)))
    r = _fit(flights, ("phi_brake",), validation_fraction=0.25)
    lg = prepare_log(inp, SysidParams().u_max, 8.0, TIMEOUT, 1.0, 0.05, str(p), None, [])
    assert lg.spans.shape == (1, 2) and lg.spans[0, 1] == pytest.approx(rel_cmd[-1] + TIMEOUT)
    assert r.n_fit + r.n_val == pytest.approx(n_span, abs=2)  # fit + held-out = the commanded span, no hover
    assert r.params["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    assert r.validation["phi"]["r2"] > 0.95
    # the same with 1 s of hover let into the fit: the braking pulls the gain away
    r_val = _fit(flights, ("phi_brake",), val=("phi_a",))
    r_hover = _fit(flights, ("phi_brake",), val=("phi_a",), settle_s=1.0)
    assert r_val.params["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    k = r_hover.params["K_phi"]
    assert k is None or abs(k / truth["K_phi"] - 1) > 0.03, k


def test_command_timeout_ends_the_command(flights: Any) -> None:
    """With the driver's 0.2 s timeout the hover gets zero command; holding the last command
    through the hover (a timeout longer than the log) breaks the fit."""
    truth = flights["phi_brake"][1]
    r = _fit(flights, ("phi_brake",))
    assert r.params["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    held = _fit(flights, ("phi_brake",), cmd_timeout_s=30.0)
    k = held.params["K_phi"]
    assert k is None or abs(k / truth["K_phi"] - 1) > 0.03 or held.validation["phi"]["r2"] < 0.9


def test_channels_without_excitation_are_not_identified(flights: Any) -> None:
    r = _fit(flights, ("phi_a",))
    for k in ("K_vz", "tau_vz", "K_theta", "tau_theta", "K_wz", "tau_wz", "A_x"):
        assert r.params[k] is None and not r.identified[k] and r.reasons[k] == "no excitation in any log", k
    assert r.delay_s["vz"] is None and r.reasons["delay_theta"] == "no excitation in any log"
    assert r.identified["K_phi"] and r.identified["tau_phi"] and "K_phi" not in r.reasons
    assert set(r.validation) == {"phi"}
    d = r.to_dict()
    assert d["params"]["K_vz"] is None and d["identified"]["K_vz"] is False and d["delay_s"]["theta"] is None
    assert d["model"]["k_vz"] == 1.2270  # the model keeps the planner's default where nothing was identified


def test_a_value_the_data_cannot_tell_from_zero_is_not_identified(tmp_path: Path) -> None:
    """vz commanded with a scaling of 3 mm/s: the response drowns in the mocap noise of the height."""
    u_max = (0.2, 0.2, 0.003, 1.5)
    p, _ = flight_log(tmp_path / "weak.mcap", ("vz",), 31, u_max=u_max, excite_s=EXCITE)
    inp = read_sysid_inputs(p, u_max=u_max)[0]
    r = identify_logs([LogIn(inp, str(p))], (), SysidParams(u_max=u_max, min_attitude_range_deg=0.0, min_speed_range_mps=0.0))
    assert r.params["K_vz"] is None and not r.identified["K_vz"]
    assert "95 % CI half-width" in r.reasons["K_vz"] and "exceeds |value|" in r.reasons["K_vz"]
    assert r.ci95["K_vz"] is not None and r.ci95["K_vz"] > 0


def test_joint_fit_of_several_logs(flights: Any) -> None:
    truth = flights["phi_a"][1]
    a, b = _fit(flights, ("phi_a",)), _fit(flights, ("phi_b",))
    ab = _fit(flights, ("phi_a", "phi_b"))
    assert ab.n_fit == a.n_fit + b.n_fit
    assert ab.params["K_phi"] == pytest.approx(truth["K_phi"], rel=0.01)
    assert ab.ci95["K_phi"] < max(a.ci95["K_phi"], b.ci95["K_phi"])  # more data, narrower interval
    # two channels from two logs in one run: each as from its own log
    both = _fit(flights, ("phi_a", "vz_a"))
    vz = _fit(flights, ("vz_a",))
    assert both.params["K_phi"] == pytest.approx(a.params["K_phi"], rel=1e-6)
    assert both.params["K_vz"] == pytest.approx(vz.params["K_vz"], rel=1e-6)
    assert both.params["K_vz"] == pytest.approx(flights["vz_a"][1]["K_vz"], rel=0.01)


def test_validation_logs(flights: Any) -> None:
    r = _fit(flights, ("phi_a", "vz_a"), val=("phi_b",))
    assert set(r.validation) == {"phi"} and r.validation["phi"]["r2"] > 0.95
    assert any("no validation log excites vz" in w for w in r.warnings)
    inp = read_sysid_inputs(flights["phi_b"][0])[0]
    t = inp.t - inp.t[0]
    c = inp.t_cmd - inp.t[0]
    assert r.n_val == pytest.approx(int(np.sum((t >= c[0]) & (t <= c[-1] + TIMEOUT))), abs=2)
