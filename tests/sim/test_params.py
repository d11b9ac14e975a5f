"""The simulator's parameter classes refuse every bad value where they are built.

Each class is walked field by field with a value of each bad kind (NaN, infinity, a string,
a boolean, a missing value, an unknown choice), then with values outside the range the
field's meaning allows and with combinations that break a cross-field rule (hand-written
below from the physics, not read from ``LIMITS``). Every refusal is a ParamError naming the
key; the defaults and a few valid non-default values are accepted.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

import pytest

from mavtool.errors import ParamError
from mavtool.params import Params, field_types, param_classes, with_overrides
from mavtool.sim.calib_log import CalibLogParams
from mavtool.sim.depth_sensor import DepthNoise
from mavtool.sim.emitter import EmitterParams
from mavtool.sim.generate import SynthOptions
from mavtool.sim.imu_model import ImuClock, ImuNoise, ImuParams
from mavtool.sim.mocap_model import MocapParams
from mavtool.sim.render import InfraredParams
from mavtool.sim.scenarios import get_scenario
from mavtool.sim.scene import Scene, SensorRig, rig_with_overrides
from mavtool.sim.sysid_channel import ChannelLogParams
from mavtool.sim.sysid_log import SysidLogParams
from mavtool.sim.texture import TextureParams, band_has_frequency

#: every parameter class of the simulator, with the arguments it needs to be built
SIM_CLASSES: dict[type[Params], dict[str, Any]] = {
    InfraredParams: {},
    TextureParams: {},
    EmitterParams: {},
    DepthNoise: {},
    MocapParams: {},
    CalibLogParams: {},
    ImuNoise: {},
    ImuClock: {"rate_hz": 250.0},
    ImuParams: {},
    SensorRig: {},
    SynthOptions: {},
    SysidLogParams: {},
    ChannelLogParams: {},
}


def test_every_sim_parameter_class_is_listed() -> None:
    found = {c for c in param_classes() if c.__module__.startswith("mavtool.sim.")}
    assert found == set(SIM_CLASSES)


@pytest.mark.parametrize("cls", list(SIM_CLASSES), ids=lambda c: c.__name__)
def test_defaults_are_valid(cls: type[Params]) -> None:
    cls(**SIM_CLASSES[cls])


def _bad_kinds(hint: Any) -> list[Any]:
    """Values of the wrong kind for a field annotated ``hint``."""
    args = typing.get_args(hint)
    optional = type(None) in args
    base = next(a for a in args if a is not type(None)) if optional else hint
    origin = typing.get_origin(base)
    out: list[Any] = [] if optional else [None]
    if base is float:
        out += [math.nan, math.inf, -math.inf, "1.0", True, (1.0,)]
    elif base is int:
        out += [math.nan, 1.5, "3", True, math.inf]
    elif base is bool:
        out += [1, "yes", None]
    elif origin is tuple:
        n = len(typing.get_args(base))
        out += ["abc", 3.0, (math.nan,) * n, (1.0,) * (n + 1), ("x",) * n, (math.inf,) * n]
    elif origin is typing.Literal:
        out += ["bogus", 3]
    elif dataclasses.is_dataclass(base):
        out += ["x", 3.0, {"a": 1}]
    return out


CASES = [
    (cls, name, bad)
    for cls in SIM_CLASSES
    for name, hint in field_types(cls).items()
    for bad in _bad_kinds(hint)
]


@pytest.mark.parametrize(("cls", "name", "bad"), CASES, ids=[f"{c.__name__}.{n}={b!r}" for c, n, b in CASES])
def test_bad_kind_of_value_is_refused(cls: type[Params], name: str, bad: Any) -> None:
    kwargs = {**SIM_CLASSES[cls], name: bad}
    with pytest.raises(ParamError) as info:
        cls(**kwargs)
    assert info.value.key.split("[")[0] == name
    assert name in str(info.value)


#: (class, fields to set, key that must be named) for values outside what the field means
OUT_OF_RANGE: list[tuple[type[Params], dict[str, Any], str]] = [
    (ImuNoise, {"accel_white": -1e-3}, "accel_white"),
    (ImuNoise, {"accel_walk": -1e-9}, "accel_walk"),
    (ImuNoise, {"gyro_white": -1.0}, "gyro_white"),
    (ImuNoise, {"gyro_walk": -1.0}, "gyro_walk"),
    (ImuNoise, {"accel_bias_init_std": -0.02}, "accel_bias_init_std"),
    (ImuNoise, {"gyro_bias_init_std": -2e-3}, "gyro_bias_init_std"),
    (ImuClock, {"rate_hz": 0.0}, "rate_hz"),
    (ImuClock, {"rate_hz": -250.0}, "rate_hz"),
    (ImuClock, {"rate_hz": 1e-320}, "rate_hz"),  # a period of infinity
    (ImuClock, {"rate_hz": 250.0, "phase_s": -1e-3}, "phase_s"),
    (ImuClock, {"rate_hz": 250.0, "phase_s": 0.004}, "phase_s"),  # a whole 4 ms period
    (ImuClock, {"rate_hz": 250.0, "jitter_s": -1e-6}, "jitter_s"),
    (ImuClock, {"rate_hz": 250.0, "jitter_s": 0.004}, "jitter_s"),  # jitter as large as the period
    (ImuClock, {"rate_hz": 400.0, "jitter_s": 0.003}, "jitter_s"),  # 2.5 ms period
    (ImuClock, {"rate_hz": 250.0, "rate_error_ppm": -1e6}, "rate_error_ppm"),  # a period of 0
    (ImuClock, {"rate_hz": 250.0, "rate_error_ppm": -2e6}, "rate_error_ppm"),
    (ImuParams, {"time_shift_cam_imu_s": 1.5}, "time_shift_cam_imu_s"),
    (ImuParams, {"time_shift_cam_imu_s": -2.0}, "time_shift_cam_imu_s"),
    (MocapParams, {"rate_hz": 0.0}, "rate_hz"),
    (MocapParams, {"rate_hz": -150.0}, "rate_hz"),
    (MocapParams, {"position_noise_m": -3e-4}, "position_noise_m"),
    (MocapParams, {"rotation_noise_rad": -1e-3}, "rotation_noise_rad"),
    (DepthNoise, {"sigma_d": -0.08}, "sigma_d"),
    (DepthNoise, {"max_range_m": 0.0}, "max_range_m"),
    (DepthNoise, {"max_range_m": 70.0}, "max_range_m"),  # beyond 65535 mm
    (DepthNoise, {"min_range_m": -0.1}, "min_range_m"),
    (DepthNoise, {"min_range_m": 5.0, "max_range_m": 4.0}, "min_range_m"),
    (DepthNoise, {"min_range_m": 4.0, "max_range_m": 4.0}, "min_range_m"),
    (DepthNoise, {"grazing_deg": 0.0}, "grazing_deg"),
    (DepthNoise, {"grazing_deg": 91.0}, "grazing_deg"),
    (DepthNoise, {"baseline_m": 0.0}, "baseline_m"),
    (DepthNoise, {"model": "kinect"}, "model"),
    (DepthNoise, {"window_px": 0}, "window_px"),
    (DepthNoise, {"window_px": 8}, "window_px"),
    (DepthNoise, {"temporal_fraction": 1.5}, "temporal_fraction"),
    (DepthNoise, {"persist_rho": -0.1}, "persist_rho"),
    (DepthNoise, {"flying_width_px": 5}, "flying_width_px"),
    (DepthNoise, {"flying_jump_px": 0.0}, "flying_jump_px"),
    (DepthNoise, {"flying_fraction": 1.1}, "flying_fraction"),
    (DepthNoise, {"hole_contrast_dn": -1.0}, "hole_contrast_dn"),
    (DepthNoise, {"subpixel_step": 2.0}, "subpixel_step"),
    (InfraredParams, {"dark_dn": -1.0}, "dark_dn"),
    (InfraredParams, {"dark_dn": 256.0}, "dark_dn"),
    (InfraredParams, {"gain_dn": -1.0}, "gain_dn"),
    (InfraredParams, {"ambient": 1.1}, "ambient"),
    (InfraredParams, {"ambient": -0.1}, "ambient"),
    (InfraredParams, {"light_dir_W": (0.0, 0.0, 0.0)}, "light_dir_W"),
    (InfraredParams, {"exposure_noise_std": -2.0}, "exposure_noise_std"),
    (TextureParams, {"texel_m": 0.0}, "texel_m"),
    (TextureParams, {"tile_size": 1000}, "tile_size"),  # not a power of two
    (TextureParams, {"tile_size": 8}, "tile_size"),
    (TextureParams, {"tile_size": 16384}, "tile_size"),
    (TextureParams, {"min_wavelength_texels": 1.5}, "min_wavelength_texels"),  # below Nyquist
    (TextureParams, {"min_wavelength_texels": 64.0, "max_wavelength_texels": 64.0}, "min_wavelength_texels"),
    (TextureParams, {"max_wavelength_texels": 2048.0}, "max_wavelength_texels"),  # longer than the 1024-texel tile
    # a 16-texel tile has frequencies of |k| n = 0, 1, sqrt 2, 2...: none in [16 / 14.5, 16 / 12.31] = [1.10, 1.30]
    (TextureParams, {"tile_size": 16, "min_wavelength_texels": 12.31, "max_wavelength_texels": 14.5}, "max_wavelength_texels"),
    (TextureParams, {"contrast": -1.0}, "contrast"),
    (TextureParams, {"smooth_texels": -0.5}, "smooth_texels"),
    (TextureParams, {"seed": -1}, "seed"),
    (EmitterParams, {"n_dots": 0}, "n_dots"),
    (EmitterParams, {"n_dots": 10**9}, "n_dots"),
    (EmitterParams, {"half_x": 0.0}, "half_x"),
    (EmitterParams, {"half_y": 11.0}, "half_y"),
    (EmitterParams, {"dot_sigma": 0.0}, "dot_sigma"),
    (EmitterParams, {"gain_dn": -1.0}, "gain_dn"),
    (EmitterParams, {"seed": -5}, "seed"),
    (CalibLogParams, {"cols": 1}, "cols"),
    (CalibLogParams, {"rows": 0}, "rows"),
    (CalibLogParams, {"square_m": 0.0}, "square_m"),
    (CalibLogParams, {"margin_m": -0.01}, "margin_m"),
    (CalibLogParams, {"board_x_m": 3.6}, "board_x_m"),  # behind the room's wall at x = 3.5
    (CalibLogParams, {"board_x_m": -2.0}, "board_x_m"),  # the camera 0.75..1.15 m in front would leave the room
    (CalibLogParams, {"board_left_y_m": 3.2}, "board_left_y_m"),
    (CalibLogParams, {"board_left_y_m": -2.5}, "board_left_y_m"),  # the 0.76 m board reaches y = -3.26
    (CalibLogParams, {"board_bottom_z_m": -0.1}, "board_bottom_z_m"),
    (CalibLogParams, {"board_bottom_z_m": 2.5}, "board_bottom_z_m"),  # 0.58 m board through the 3 m ceiling
    (CalibLogParams, {"image_rate_hz": 0.0}, "image_rate_hz"),
    (CalibLogParams, {"image_rate_hz": 120.0}, "image_rate_hz"),
    (CalibLogParams, {"depth_every": -1}, "depth_every"),
    (CalibLogParams, {"blur_every": -1}, "blur_every"),
    (CalibLogParams, {"blur_px": 0}, "blur_px"),
    (CalibLogParams, {"dark_dn": -1.0}, "dark_dn"),
    (CalibLogParams, {"light_dn": 300.0}, "light_dn"),
    (CalibLogParams, {"dark_dn": 205.0, "light_dn": 35.0}, "dark_dn"),
    (CalibLogParams, {"exposure_noise_dn": -2.0}, "exposure_noise_dn"),
    (CalibLogParams, {"supersample": 0}, "supersample"),
    (CalibLogParams, {"supersample": 64}, "supersample"),
    (CalibLogParams, {"T_M_C_rot_std_rad": -0.1}, "T_M_C_rot_std_rad"),
    (CalibLogParams, {"T_M_C_trans_std_m": -0.01}, "T_M_C_trans_std_m"),
    (SysidLogParams, {"cmd_rate_hz": 0.0}, "cmd_rate_hz"),
    (SysidLogParams, {"sim_rate_hz": -300.0}, "sim_rate_hz"),
    (SysidLogParams, {"mocap_rate_hz": 0.0}, "mocap_rate_hz"),
    (SysidLogParams, {"sim_rate_hz": 10.0}, "sim_rate_hz"),  # slower than the 20 Hz commands
    (SysidLogParams, {"mocap_rate_hz": 400.0}, "sim_rate_hz"),  # mocap faster than the 300 Hz integration
    (SysidLogParams, {"step_hold_s": (0.0, 2.5)}, "step_hold_s"),
    (SysidLogParams, {"step_hold_s": (2.5, 0.6)}, "step_hold_s"),
    (SysidLogParams, {"tilt_amp_rad": math.pi / 2}, "tilt_amp_rad"),
    (SysidLogParams, {"vz_amp": -0.6}, "vz_amp"),
    (SysidLogParams, {"wz_amp": -1.0}, "wz_amp"),
    (SysidLogParams, {"chirp_fraction": 1.5}, "chirp_fraction"),
    (SysidLogParams, {"chirp_fraction": -0.1}, "chirp_fraction"),
    (SysidLogParams, {"kp_pos": -0.06}, "kp_pos"),
    (SysidLogParams, {"kd_pos": -0.12}, "kd_pos"),
    (SysidLogParams, {"kp_z": -0.8}, "kp_z"),
    (SysidLogParams, {"sigma_acc": -0.01}, "sigma_acc"),
    (SysidLogParams, {"sigma_att_rate": -0.01}, "sigma_att_rate"),
    (SensorRig, {"ir_rate_hz": 0.0}, "ir_rate_hz"),
    (SensorRig, {"ir_rate_hz": 200.0}, "ir_rate_hz"),
    (SensorRig, {"depth_rate_hz": -60.0}, "depth_rate_hz"),
    (SensorRig, {"depth_rate_hz": 91.0}, "depth_rate_hz"),
    (SensorRig, {"exposure_noise_std": -1.0}, "exposure_noise_std"),
    (SynthOptions, {"duration_s": 0.0}, "duration_s"),
    (SynthOptions, {"duration_s": -1.0}, "duration_s"),
    (SynthOptions, {"seed": -1}, "seed"),
    (SynthOptions, {"seed": 2**32}, "seed"),
    (SynthOptions, {"depth_rate_hz": 0.0}, "depth_rate_hz"),
    (SynthOptions, {"depth_rate_hz": 91.0}, "depth_rate_hz"),
    (SynthOptions, {"fmt": "ros1", "compression": "zstd"}, "compression"),
    (ChannelLogParams, {"cmd_rate_hz": 0}, "cmd_rate_hz"),
    (ChannelLogParams, {"sim_rate_hz": 500}, "sim_rate_hz"),
    (ChannelLogParams, {"sim_rate_hz": 10}, "sim_rate_hz"),
    (ChannelLogParams, {"mocap_rate_hz": 250}, "sim_rate_hz"),
    (ChannelLogParams, {"mocap_rate_hz": 0}, "mocap_rate_hz"),
    (ChannelLogParams, {"hold_s": (0, 0.8)}, "hold_s"),
    (ChannelLogParams, {"hold_s": (0.8, 0.3)}, "hold_s"),
    (ChannelLogParams, {"cmd_timeout_s": -0.2}, "cmd_timeout_s"),
    (ChannelLogParams, {"brake_gain": -0.1}, "brake_gain"),
    (ChannelLogParams, {"k_wz": 0}, "k_wz"),
    (ChannelLogParams, {"tau_wz": 0}, "tau_wz"),
    (ChannelLogParams, {"sigma_acc": -0.01}, "sigma_acc"),
    (ChannelLogParams, {"sigma_att_rate": -0.01}, "sigma_att_rate"),
]


@pytest.mark.parametrize(("cls", "kwargs", "key"), OUT_OF_RANGE, ids=[f"{c.__name__}-{k}-{i}" for i, (c, _, k) in enumerate(OUT_OF_RANGE)])
def test_value_outside_its_meaning_is_refused(cls: type[Params], kwargs: dict[str, Any], key: str) -> None:
    with pytest.raises(ParamError) as info:
        cls(**{**SIM_CLASSES[cls], **kwargs})
    assert info.value.key.split("[")[0] == key  # a tuple's element: step_hold_s[0]


def test_every_number_has_a_rule() -> None:
    numbers = (float, int)
    for cls in SIM_CLASSES:
        for name, hint in field_types(cls).items():
            args = [a for a in typing.get_args(hint) if a is not type(None) and a is not Ellipsis]
            kinds = [hint] if hint in numbers else args
            if any(k in numbers for k in kinds):
                assert name in cls.LIMITS, f"{cls.__name__}.{name}"


def test_every_sim_field_has_an_out_of_range_or_any_case() -> None:
    """Each number that is not 'any' finite value has a hand-written case above."""
    covered = {(c, k) for c, _, k in OUT_OF_RANGE}
    for cls in SIM_CLASSES:
        for name in field_types(cls):
            rule = cls.LIMITS.get(name)
            if rule is None or rule == "any":
                continue
            assert (cls, name) in covered, f"{cls.__name__}.{name} ({rule})"


#: valid values near the edges: accepted and kept as given
VALID: list[tuple[type[Params], dict[str, Any]]] = [
    (ImuNoise, {"accel_white": 0.0, "gyro_walk": 0.0}),
    (ImuClock, {"rate_hz": 250.0, "phase_s": 0.0039, "jitter_s": 0.0039}),
    (ImuClock, {"rate_hz": 250.0, "rate_error_ppm": -999_999.0}),
    (MocapParams, {"rate_hz": 1.0, "position_noise_m": 0.0}),
    (DepthNoise, {"min_range_m": 0.0, "max_range_m": 65.535, "grazing_deg": 90.0}),
    (DepthNoise, {"window_px": 31, "temporal_fraction": 1.0, "persist_rho": 1.0, "flying_width_px": 4, "flying_fraction": 1.0,
                  "hole_contrast_dn": 0.0, "subpixel_step": 0.0, "model": "ideal"}),
    (InfraredParams, {"dark_dn": 0.0, "ambient": 1.0, "light_dir_W": (0, 0, -1)}),
    (TextureParams, {"tile_size": 16, "min_wavelength_texels": 2.0, "max_wavelength_texels": 16.0, "contrast": 0.0}),
    (TextureParams, {"min_wavelength_texels": 4.0, "max_wavelength_texels": 4.001}),  # |k| = 256 / 1024 = 1/4
    (SysidLogParams, {"sim_rate_hz": 150.0, "mocap_rate_hz": 150.0, "step_hold_s": (1.0, 1.0)}),
    (SynthOptions, {"duration_s": 1e-3, "seed": 2**32 - 1, "depth_rate_hz": 90.0, "fmt": "ros1", "compression": "lz4"}),
    (CalibLogParams, {"depth_every": 0, "blur_every": 0}),
]


@pytest.mark.parametrize(("cls", "kwargs"), VALID, ids=[f"{c.__name__}-{i}" for i, (c, _) in enumerate(VALID)])
def test_valid_edge_values_are_accepted(cls: type[Params], kwargs: dict[str, Any]) -> None:
    p = cls(**{**SIM_CLASSES[cls], **kwargs})
    for k, v in kwargs.items():
        assert getattr(p, k) == (tuple(v) if isinstance(v, list) else v)


def test_replace_and_overrides_validate_too() -> None:
    with pytest.raises(ParamError, match="jitter_s"):
        dataclasses.replace(ImuParams().gyro_clock, jitter_s=0.01)
    with pytest.raises(ParamError) as info:
        with_overrides(ImuParams(), ["accel_clock.rate_hz=0"])
    assert info.value.key == "accel_clock.rate_hz"
    assert with_overrides(ImuParams(), ["gyro_clock.rate_hz=200"]).gyro_clock.rate_hz == 200.0


def test_band_has_frequency_matches_the_spectrum() -> None:
    """The band check equals a brute-force look at every frequency of the rfft2 grid."""
    import numpy as np

    def brute(n: int, lo: float, hi: float) -> bool:
        ky = np.fft.fftfreq(n)[:, None]
        kx = np.fft.rfftfreq(n)[None, :]
        kr = np.sqrt(ky * ky + kx * kx)
        return bool(((kr >= 1.0 / hi) & (kr <= 1.0 / lo)).any())

    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(400):
        n = int(2 ** rng.integers(4, 8))
        lo = float(rng.uniform(2.0, n))
        hi = lo * (1.0 + float(rng.uniform(0.0, 0.05)))
        assert band_has_frequency(n, lo, hi) == brute(n, lo, hi), (n, lo, hi)
        hits += brute(n, lo, hi)
    assert 0 < hits < 400  # both outcomes were exercised


def test_scene_refuses_a_duration_or_decimation_it_would_divide_by() -> None:
    scene = get_scenario("imu-static")
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ParamError, match="duration_s"):
            scene.with_(duration_s=bad)
    with pytest.raises(ParamError, match="truth_imu_decimation"):
        scene.with_(truth_imu_decimation=0)
    assert isinstance(scene.with_(duration_s=1.0), Scene)


@pytest.mark.parametrize(
    ("doc", "key"),
    [
        ({"mocap": {"rate_hz": 0}}, "mocap.rate_hz"),
        ({"gyro_clock": {"jitter_s": 0.01}}, "gyro_clock.jitter_s"),
        ({"accel_clock": {"rate_hz": "fast"}}, "accel_clock.rate_hz"),
        ({"imu": {"accel_white": -1}}, "imu.accel_white"),
        ({"imu": {"time_shift_cam_imu_s": math.nan}}, "imu.time_shift_cam_imu_s"),
        ({"imu": {"accel_whit": 1}}, "imu.accel_whit"),
        ({"camera": {"depth_rate_hz": 0}}, "camera.depth_rate_hz"),
        ({"camera": {"fps": 30}}, "camera.fps"),
        ({"camera": 30}, "camera"),
        ({"lidar": {}}, "lidar"),
    ],
)
def test_rig_overrides_name_the_file_and_the_dotted_key(doc: dict[str, Any], key: str, tmp_path: Path) -> None:
    rig = get_scenario("vio-lab").rig
    with pytest.raises(ParamError) as info:
        rig_with_overrides(rig, doc, "cfg.yaml")
    assert info.value.key == key and info.value.source == "cfg.yaml"
    assert str(info.value).startswith(f"cfg.yaml: {key} = ")


def test_rig_overrides_keep_the_values_a_section_does_not_name() -> None:
    rig = get_scenario("vio-lab").rig
    out = rig_with_overrides(rig, {"gyro_clock": {"rate_hz": 200}, "imu": {"time_shift_cam_imu_s": 0.005}})
    assert out.imu.gyro_clock == dataclasses.replace(rig.imu.gyro_clock, rate_hz=200.0)
    assert out.imu.noise == rig.imu.noise and out.imu.time_shift_cam_imu_s == 0.005
    # a rig without mocap: the section is still checked, and mocap stays off
    still = get_scenario("imu-static").rig
    assert rig_with_overrides(still, {"mocap": {"rate_hz": 100}}).mocap is None
    with pytest.raises(ParamError, match=r"mocap\.rate_hz"):
        rig_with_overrides(still, {"mocap": {"rate_hz": 0}})
