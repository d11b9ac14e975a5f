"""The planner's parameters refuse what makes no sense, where they are built (issue 14).

The refused values are written down from what each quantity means (a time constant or a
step must be > 0, a weight must not be negative, a probability bound lies in (0, 0.5)),
not read back from the classes' LIMITS; the accepted edge values show the limits are not
stricter than the meaning. The RK4 rule between sections is checked against a direct
integration with the model.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtool.errors import BadInput, ParamError
from mavtool.plan.params import (
    MpcParams,
    PlanParams,
    SimParams,
    load_plan_params,
    plan_params_from_dict,
)
from mavtool.vehicle.dynamics import rk4_step
from mavtool.vehicle.params import BebopParams

NAN, INF = math.nan, math.inf
NOT_NUMBERS: list[Any] = [NAN, INF, -INF, "abc", None, True, [1.0]]

#: field -> values that mean nothing for it (besides NOT_NUMBERS)
BEBOP_BAD: dict[str, list[Any]] = {
    "k_vz": [0.0, -1.2], "k_phi": [0.0, -1.0], "k_theta": [0.0, -1.0],  # a gain <= 0: no or reversed response
    "tau_vz": [0.0, -0.3], "tau_phi": [0.0, -0.2], "tau_theta": [0.0, -1e-9],  # time constants
    "a_x": [-0.1], "a_y": [-1e-6],  # negative drag feeds energy in
    "delay_vz": [-0.01, 1.5], "delay_phi": [-0.01, 1.5], "delay_theta": [-1e-9, 1.5], "delay_wz": [-0.01, 2.0],
    "g": [0.0, -9.81],
}
MPC_BAD: dict[str, list[Any]] = {
    "n_steps": [0, -1, 1.5, "25", 10**6],
    "dt": [0.0, -0.06],
    "r_mav": [0.0, -0.4],
    "n_obstacles": [0, -2, 2.5, 1000],
    "delta": [0.0, -0.1, 0.5, 0.7, 1.0],  # from 0.5 on the "tightening" loosens
    "max_tilt_deg": [0.0, -12.0, 90.0, 135.0],  # tan(90 deg) diverges
    "max_vz": [0.0, -1.0], "max_yaw_rate_deg": [0.0, -90.0],
    "q_goal": [-60.0], "goal_norm_min": [0.0, -1.0],
    "q_obs": [-1.0], "lambda_obs": [0.0, -4.0], "r_obs": [-1.3],
    "q_vel": [-40.0], "v_max": [0.0, -1.5], "lambda_vel": [0.0, -0.08], "q_yaw": [-4.0],
    "w_slack_obs": [0.0, -1e4], "w_slack_fov": [0.0, -1e2],  # a free slack makes the NLP unbounded
    "fov_range": [0.0, -5.0], "fov_margin": [-0.3], "look_range": [-1.0], "look_margin_deg": [-1.0, 90.0], "look_speed_min": [-0.5],
    "tol": [0.0, -1e-4], "max_iter": [0, -1, 2.5, 10**9], "mu_init": [0.0, -0.1],
    "w_process_pos": [-1e-4], "w_process_vel": [-1e-3], "sigma0_pos": [-0.05],
    "z_min": [], "z_max": [],
}
SIM_BAD: dict[str, list[Any]] = {
    "control_rate_hz": [0.0, -15.0, 1e6],
    "substeps": [0, -4, 1.5, 10**4],
    "process_noise_acc": [-0.15], "est_noise_pos": [-0.02], "est_noise_vel": [-0.05],
    "obs_pos_err": [-0.26], "obs_vel_err": [-0.43], "obs_noise_tau": [0.0, -0.5], "sigma_v_max": [-0.3],
    "sense_range": [-6.0], "goal_tol": [0.0, -0.4], "depth_max_coast": [-1.0], "depth_rate_hz": [0.0, -60.0, 2000.0],
    "time_limit": [-1.0, 1e9],
}
#: fields for which +infinity means something ("report every obstacle")
INF_OK = {"sense_range"}
#: values at the edge of the meaning that must be taken
ACCEPTED: list[tuple[type, str, Any]] = [
    (BebopParams, "a_x", 0.0), (BebopParams, "a_y", 0.0),
    (MpcParams, "n_steps", 1), (MpcParams, "n_obstacles", 1), (MpcParams, "delta", 0.49), (MpcParams, "delta", 1e-6),
    (MpcParams, "q_goal", 0.0), (MpcParams, "q_u", (0.0, 0.0, 0.0, 0.0)), (MpcParams, "fov_margin", 0.0),
    (MpcParams, "r_obs", 0.0), (MpcParams, "z_min", -5.0), (MpcParams, "sigma0_pos", 0.0),
    (SimParams, "sense_range", INF), (SimParams, "sense_range", 0.0), (SimParams, "time_limit", 0.0),
    (SimParams, "process_noise_acc", 0.0), (SimParams, "depth_max_coast", 0.0), (SimParams, "substeps", 1),
]

CASES = [
    pytest.param(cls, name, value, id=f"{cls.__name__}.{name}={value!r}")
    for cls, table in ((BebopParams, BEBOP_BAD), (MpcParams, MPC_BAD), (SimParams, SIM_BAD))
    for name, values in table.items()
    for value in values + [v for v in NOT_NUMBERS if not (name in INF_OK and v == INF)]
]


def test_the_tables_cover_every_field() -> None:
    for cls, table in ((BebopParams, BEBOP_BAD), (MpcParams, MPC_BAD), (SimParams, SIM_BAD)):
        numbers = {f.name for f in dataclasses.fields(cls) if isinstance(getattr(cls(), f.name), int | float)
                   and not isinstance(getattr(cls(), f.name), bool)}
        assert numbers <= set(table), f"{cls.__name__}: no bad values for {sorted(numbers - set(table))}"


@pytest.mark.parametrize(("cls", "name", "value"), CASES)
def test_bad_values_are_refused(cls: type, name: str, value: Any) -> None:
    with pytest.raises(ParamError) as err:
        cls(**{name: value})
    assert err.value.key == name
    assert "\n" not in str(err.value)
    with pytest.raises(ParamError):  # also where an existing set is changed
        dataclasses.replace(cls(), **{name: value})


@pytest.mark.parametrize(("cls", "name", "value"), ACCEPTED, ids=lambda v: repr(v) if not isinstance(v, type) else v.__name__)
def test_edge_values_that_mean_something_are_taken(cls: type, name: str, value: Any) -> None:
    assert getattr(cls(**{name: value}), name) == value


@pytest.mark.parametrize("value", [(1.0, 1.0, 1.0), (1.0,) * 5, (1.0, 1.0, -1.0, 1.0), (1.0, NAN, 1.0, 1.0), "2,2,2,1"])
def test_input_weights_are_four_non_negative_numbers(value: Any) -> None:
    with pytest.raises(ParamError) as err:
        MpcParams(q_u=value)
    assert err.value.key.startswith("q_u")


@pytest.mark.parametrize(("name", "value"), [("solver", "bogus"), ("solver", "IPOPT"), ("solver", 3),
                                             ("obstacle_cov_growth", "linear"), ("fov_constraint", "yes"),
                                             ("jit", 1)])
def test_choices_and_flags(name: str, value: Any) -> None:
    with pytest.raises(ParamError) as err:
        MpcParams(**{name: value})
    assert err.value.key == name


def test_floor_below_ceiling() -> None:
    with pytest.raises(ParamError, match="z_max") as err:
        MpcParams(z_min=2.5, z_max=2.5)
    assert err.value.key == "z_min"
    assert MpcParams(z_min=-1.0, z_max=-0.5).z_max == -0.5


def _rk4_bound() -> float:
    """Where the RK4 amplification 1 + z + z^2/2 + z^3/6 + z^4/24 of dx/dt = x z/h is 1 again (z < 0)."""
    roots = np.roots([1 / 24, 1 / 6, 1 / 2, 1, 0])
    real = roots[np.isclose(roots.imag, 0) & (roots.real < -1e-9)].real
    return float(-real[0])


def _roll_after(model: BebopParams, h: float, steps: int) -> float:
    """|phi| after ``steps`` RK4 steps of h from phi = 0.1 rad with phi_d = 0 (the roll loop alone)."""
    x = np.zeros(9)
    x[6] = 0.1
    for _ in range(steps):
        x = rk4_step(x, np.zeros(4), h, model)
    return abs(float(x[6]))


def test_mpc_step_must_be_stable_for_the_fastest_loop() -> None:
    model = BebopParams()
    bound = _rk4_bound() * model.tau_phi  # the roll/pitch loops are the fastest (1 / 0.2386 s)
    assert _roll_after(model, 0.98 * bound, 200) < 0.1  # decays below the bound
    assert _roll_after(model, 1.02 * bound, 200) > 1.0  # grows without bound above it
    ok = PlanParams(mpc=MpcParams(dt=0.98 * bound))
    assert ok.mpc.dt == pytest.approx(0.98 * bound)
    with pytest.raises(ParamError) as err:
        PlanParams(mpc=MpcParams(dt=1.02 * bound))
    assert err.value.key == "mpc.dt" and "model.tau_phi" in str(err.value)
    # a tiny time constant (the limit tau -> 0 hung the solver) is refused with the default step
    with pytest.raises(ParamError) as err:
        PlanParams(model=BebopParams(tau_vz=1e-4))
    assert err.value.key == "mpc.dt" and "model.tau_vz" in str(err.value)


def test_simulation_step_must_be_stable_too() -> None:
    model = BebopParams()
    bound = _rk4_bound() * model.tau_phi
    rate = 1.0 / (1.02 * bound)  # one substep per control period of 1.02 bound
    with pytest.raises(ParamError) as err:
        PlanParams(sim=SimParams(control_rate_hz=rate, substeps=1))
    assert err.value.key == "sim.substeps"
    assert PlanParams(sim=SimParams(control_rate_hz=rate, substeps=2)).sim.substeps == 2


def test_the_mpc_checks_its_step_and_solver_without_plan_params() -> None:
    from mavtool.plan.mpc import CcMpc

    with pytest.raises(ParamError) as err:
        CcMpc(MpcParams(dt=1.0))  # 1 s > 2.785 x 0.2386 s
    assert err.value.key == "dt"
    with pytest.raises(ParamError) as err:
        CcMpc(MpcParams(), solver="bogus")
    assert (err.value.key, err.value.value) == ("solver", "bogus")
    assert isinstance(err.value, ValueError)  # callers that caught the old ValueError still do


def test_a_run_too_large_to_hold_is_refused_before_it_starts() -> None:
    # a day at 1 kHz with 4 substeps: 8.64e7 solves
    with pytest.raises(ParamError) as err:
        SimParams(control_rate_hz=1000.0, time_limit=86400.0)
    assert err.value.key == "time_limit"
    # the scenario's own limit (time_limit 0) is checked where the run starts
    from mavtool.plan.planner import CcMpcPlanner
    from mavtool.plan.simulate import simulate_run
    from mavtool.plan.worlds import make_scenario

    params = PlanParams(sim=SimParams(control_rate_hz=1000.0, substeps=100))
    scen = make_scenario("two-humans", 0)  # 30 s: 3e4 solves, 3e6 samples
    with pytest.raises(ParamError) as err:
        simulate_run(scen, CcMpcPlanner(params.mpc, params.model), params, seed=0)
    assert err.value.key == "sim.time_limit"


def test_yaml_errors_name_the_file_and_the_dotted_key(tmp_path: Path) -> None:
    cases = {
        "mpc:\n  n_steps: 0\n": "mpc.n_steps",
        "mpc:\n  solver: bogus\n": "mpc.solver",
        "mpc:\n  dt: -0.06\n": "mpc.dt",
        "model:\n  tau_phi: 0\n": "model.tau_phi",
        "sim:\n  obs_noise_tau: .nan\n": "sim.obs_noise_tau",
        "sim:\n  control_rate_hz: 0\n": "sim.control_rate_hz",
        "mpc:\n  q_u: [1, 2, 3]\n": "mpc.q_u",
        "mpc:\n  no_such_weight: 1\n": "mpc.no_such_weight",
        "extra:\n  a: 1\n": "extra",
        "mpc: 3\n": "mpc",
        "- 1\n- 2\n": "PlanParams",
    }
    for text, key in cases.items():
        p = tmp_path / "plan.yaml"
        p.write_text(text)
        with pytest.raises(ParamError) as err:
            load_plan_params(p)
        assert err.value.key == key, text
        assert err.value.source == str(p)
        assert str(err.value).startswith(f"{p}: {key}")


def test_a_file_that_is_not_yaml_text_is_bad_input(tmp_path: Path) -> None:
    p = tmp_path / "plan.yaml"
    p.write_bytes(bytes(range(256)))
    with pytest.raises(BadInput, match="UTF-8"):
        load_plan_params(p)


def test_mappings_keep_the_defaults_and_types() -> None:
    p = plan_params_from_dict({"mpc": {"n_steps": 10, "q_u": [1, 1, 1, 1]}, "sim": {"time_limit": 5}}, "x.yaml")
    assert p.mpc.n_steps == 10 and p.mpc.q_u == (1.0, 1.0, 1.0, 1.0) and p.sim.time_limit == 5.0
    assert p.model == BebopParams() and p.mpc.dt == MpcParams().dt
    assert plan_params_from_dict({}) == PlanParams() == load_plan_params(None)

