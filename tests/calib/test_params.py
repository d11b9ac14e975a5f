"""The parameter classes of mavtool.calib refuse every bad value where they are built (issue 14).

Each class keeps its thesis defaults, takes the edges of its ranges that are meaningful and
refuses values outside them, of the wrong type, non-finite, unknown choices and broken
cross-field rules, with a ParamError naming the key; YAML errors name the file and dotted key.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavtool.calib.allan_analysis import AllanParams
from mavtool.calib.allan_fit import FitParams
from mavtool.calib.mocap import CalibMocapParams, read_transform_file
from mavtool.calib.mocap_pattern import PatternSpec
from mavtool.calib.numerics import check_positions
from mavtool.calib.sysid import TAU_BOUNDS, SysidParams, _weak_fits
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput, ParamError
from mavtool.params import param_classes

NAN, INF = math.nan, math.inf

BAD: dict[type, list[tuple[str, Any]]] = {
    FitParams: [
        ("white_read_tau_s", 0.0), ("white_read_tau_s", -1.0), ("white_read_tau_s", NAN), ("white_read_tau_s", INF),
        ("rw_read_tau_s", 0.0), ("rw_read_tau_s", "3"), ("slope_tol", 0.0), ("slope_tol", 0.5), ("slope_tol", -0.1),
        ("slope_window_decades", 0.0), ("slope_window_decades", INF), ("min_fit_points", 0), ("min_fit_points", 2.5),
        ("min_fit_points", True), ("trim_sigma", 0.0), ("trim_sigma", NAN), ("bias_instability_factor", 0.0),
        ("bias_instability_factor", 1.5), ("bias_instability_factor", None),
    ],
    AllanParams: [
        ("taus_per_decade", 0), ("taus_per_decade", 101), ("taus_per_decade", 16.5), ("taus_per_decade", "16"),
        ("max_tau_fraction", 0.0), ("max_tau_fraction", 0.51), ("max_tau_fraction", NAN), ("confidence", 0.0),
        ("confidence", 1.0), ("confidence", INF), ("gap_factor", 1.0), ("gap_factor", 0.5), ("gap_factor", INF),
        ("gaps", "bogus"), ("gaps", 1), ("combine", "median"), ("combine", None), ("held_fraction", -0.01),
        ("held_fraction", 1.01), ("held_fraction", NAN), ("fit", {"slope_tol": 0.1}), ("fit", "x"),
    ],
    CalibMocapParams: [
        ("alpha", 0.0), ("alpha", 1.0001), ("alpha", NAN), ("alpha", INF), ("alpha", "0.1"), ("max_reprojection_px", 0.0),
        ("max_reprojection_px", -INF), ("max_reprojection_px", NAN), ("max_edge_width_px", 0.0), ("huber_k", 0.0),
        ("huber_k", INF), ("max_mocap_gap_s", 0.0), ("max_mocap_gap_s", -0.05), ("min_landmark_angle_deg", -1.0),
        ("min_landmark_angle_deg", 90.0), ("floor_band_m", 0.0), ("floor_max_frames", 0), ("floor_max_frames", 1.5),
        ("floor_stride", 0), ("floor_stride", -4), ("floor_max_range_m", 0.0), ("floor_max_range_m", INF),
    ],
    PatternSpec: [
        ("kind", "circles"), ("kind", 3), ("cols", 1), ("cols", 1001), ("cols", 9.5), ("rows", 1), ("rows", "6"),
        ("square_m", 0.0), ("square_m", -0.06), ("square_m", NAN), ("square_m", INF), ("marker_m", -0.01),
        ("marker_m", INF), ("dictionary", 4),
    ],
    SysidParams: [
        ("u_max", (0.2, 0.2, 1.0)), ("u_max", (0.2, 0.2, 1.0, 1.0, 1.0)), ("u_max", (0.2, 0.2, 0.0, 1.0)),
        ("u_max", (0.2, NAN, 1.0, 1.0)), ("u_max", (0.2, 0.2, 1.0, INF)), ("u_max", (1.6, 0.2, 1.0, 1.0)),
        ("u_max", (0.2, 2.0, 1.0, 1.0)), ("u_max", 0.2), ("validation_fraction", 0.0), ("validation_fraction", 1.0),
        ("validation_horizon_s", 0.0), ("validation_horizon_s", INF), ("grid_dt_s", 0.0), ("grid_dt_s", 0.2),
        ("grid_dt_s", -0.001), ("cutoff_hz", 0.0), ("cutoff_hz", 1e-300), ("cutoff_hz", 2000.0), ("drag_cutoff_hz", 0.001),
        ("drag_cutoff_hz", 8.5), ("min_attitude_range_deg", -1.0), ("min_speed_range_mps", NAN), ("g", 0.0), ("g", -9.81),
    ],
}

GOOD: dict[type, list[tuple[str, Any]]] = {
    FitParams: [("slope_tol", 0.499), ("min_fit_points", 1), ("bias_instability_factor", 1.0), ("white_read_tau_s", 2)],
    AllanParams: [("taus_per_decade", 1), ("taus_per_decade", 100), ("max_tau_fraction", 0.5), ("held_fraction", 0.0),
                  ("held_fraction", 1.0), ("gaps", "refuse"), ("combine", "mean"), ("gap_factor", 1.01)],
    CalibMocapParams: [("alpha", 1.0), ("max_reprojection_px", INF), ("max_edge_width_px", INF), ("min_landmark_angle_deg", 0.0),
                       ("floor_max_frames", 1), ("floor_stride", 1)],
    PatternSpec: [("cols", 2), ("rows", 1000), ("marker_m", 0.0)],
    SysidParams: [("grid_dt_s", 0.1), ("cutoff_hz", 1000.0), ("drag_cutoff_hz", 8.0), ("min_attitude_range_deg", 0.0),
                  ("u_max", [0.2, 0.2, 1.0, 1.5])],
}


def test_the_calib_classes_are_parameter_classes() -> None:
    assert set(BAD) <= set(param_classes())


def test_defaults_are_the_thesis_values() -> None:
    a = AllanParams()
    assert (a.taus_per_decade, a.max_tau_fraction, a.confidence, a.gap_factor, a.gaps, a.combine, a.held_fraction) == (
        16, 0.25, 0.683, 1.5, "split", "max", 0.2)
    f = FitParams()
    assert (f.white_read_tau_s, f.rw_read_tau_s, f.slope_tol, f.slope_window_decades, f.min_fit_points, f.trim_sigma,
            f.bias_instability_factor) == (1.0, 3.0, 0.1, 0.5, 3, 3.0, 0.664)
    c = CalibMocapParams()
    assert (c.alpha, c.max_reprojection_px, c.max_edge_width_px, c.huber_k, c.max_mocap_gap_s, c.min_landmark_angle_deg,
            c.floor_band_m, c.floor_max_frames, c.floor_stride, c.floor_max_range_m) == (
        0.01, 1.0, 5.0, 1.345, 0.05, 20.0, 0.15, 40, 4, 5.0)
    s = SysidParams()
    assert (s.validation_fraction, s.validation_horizon_s, s.grid_dt_s, s.cutoff_hz, s.drag_cutoff_hz, s.g) == (
        0.25, 5.0, 0.001, 8.0, 1.5, 9.81)
    assert s.u_max == pytest.approx((np.deg2rad(12.0), np.deg2rad(12.0), 1.0, np.deg2rad(90.0)))
    assert dataclasses.astuple(PatternSpec()) == ("chessboard", 9, 6, 0.06, 0.0, "DICT_4X4_50")


@pytest.mark.parametrize(("cls", "key", "value"), [pytest.param(c, k, v, id=f"{c.__name__}.{k}={v!r}")
                                                    for c, cases in BAD.items() for k, v in cases])
def test_bad_value_is_refused(cls: type, key: str, value: Any) -> None:
    with pytest.raises(ParamError) as err:
        dataclasses.replace(cls(), **{key: value})
    assert err.value.key.split("[")[0] == key
    assert "\n" not in str(err.value)
    with pytest.raises(ParamError):  # the same through the constructor
        cls(**{key: value})


@pytest.mark.parametrize(("cls", "key", "value"), [pytest.param(c, k, v, id=f"{c.__name__}.{k}={v!r}")
                                                    for c, cases in GOOD.items() for k, v in cases])
def test_edge_values_are_taken(cls: type, key: str, value: Any) -> None:
    obj = dataclasses.replace(cls(), **{key: value})
    got = getattr(obj, key)
    assert got == (tuple(value) if isinstance(value, list) else value)
    assert type(got) is type(getattr(cls(), key))  # ints become floats, lists tuples


def test_allan_fit_from_a_mapping_is_checked() -> None:
    p = AllanParams.from_dict({"taus_per_decade": 10, "fit": {"slope_tol": 0.05}})
    assert p.fit.slope_tol == 0.05 and p.taus_per_decade == 10
    with pytest.raises(ParamError) as err:
        AllanParams.from_dict({"fit": {"slope_tol": 0.6}})
    assert err.value.key == "fit.slope_tol"


@pytest.mark.parametrize(
    ("text", "key"),
    [("allan:\n  fit:\n    trim_sigma: -1\n", "allan.fit.trim_sigma"), ("allan:\n  gaps: bogus\n", "allan.gaps"),
     ("confidence: 2\n", "confidence"), ("fit: {bogus: 1}\n", "fit.bogus")],
)
def test_allan_yaml_names_file_and_dotted_key(tmp_path: Path, text: str, key: str) -> None:
    p = tmp_path / "a.yaml"
    p.write_text(text)
    with pytest.raises(ParamError) as err:
        AllanParams.from_yaml(p)
    assert (err.value.key, err.value.source) == (key, str(p))


@pytest.mark.parametrize("cls", [AllanParams, CalibMocapParams, SysidParams])
def test_yaml_files_that_are_not_text(tmp_path: Path, cls: Any) -> None:
    for name, data in (("b.yaml", bytes(range(256))), ("l.yaml", "gr\xfc\xdfe: 1\n".encode("latin-1"))):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(BadInput, match="UTF-8") as err:
            cls.from_yaml(p)
        assert err.value.path == str(p)


def test_calib_and_sysid_yaml_name_file_and_key(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("huber_k: 0\n")
    with pytest.raises(ParamError) as err:
        CalibMocapParams.from_yaml(p)
    assert (err.value.key, err.value.source) == ("huber_k", str(p))
    p.write_text("u_max: [0.2, 0.2, -1, 1]\n")
    with pytest.raises(ParamError) as err:
        SysidParams.from_yaml(p)
    assert (err.value.key, err.value.source) == ("u_max[2]", str(p))


def test_sysid_cross_field_rules() -> None:
    with pytest.raises(ParamError, match="cutoff_hz") as err:
        SysidParams(cutoff_hz=2.0, drag_cutoff_hz=2.5)
    assert err.value.key == "drag_cutoff_hz"
    assert SysidParams(cutoff_hz=2.0, drag_cutoff_hz=2.0).drag_cutoff_hz == 2.0
    with pytest.raises(ParamError, match="pi/2") as err:
        SysidParams(u_max=(0.2, np.pi / 2, 1.0, 1.0))
    assert err.value.key == "u_max"


@pytest.mark.parametrize(
    ("fields", "key"),
    [({"kind": "charuco", "cols": 3, "rows": 3, "marker_m": 0.03, "square_m": 0.04}, "cols"),
     ({"kind": "charuco", "cols": 6, "rows": 4, "marker_m": 0.04, "square_m": 0.04}, "marker_m"),
     ({"kind": "charuco", "cols": 6, "rows": 4, "marker_m": 0.0, "square_m": 0.04}, "marker_m"),
     ({"kind": "charuco", "cols": 6, "rows": 4, "marker_m": 0.03, "square_m": 0.04, "dictionary": "DICT_9X9_50"}, "dictionary")],
)
def test_charuco_cross_field_rules(fields: dict[str, Any], key: str) -> None:
    with pytest.raises(ParamError) as err:
        PatternSpec(**fields)
    assert err.value.key == key


def test_chessboard_ignores_the_charuco_fields() -> None:
    assert PatternSpec("chessboard", 9, 6, 0.025, 0.0, "whatever").dictionary == "whatever"


@pytest.mark.parametrize(
    ("text", "key"),
    [("chessboard:9x6", "pattern"), ("chess:9x6:0.1", "pattern"), ("chessboard:9:0.1", "pattern"),
     ("chessboard:9x6:abc", "pattern"), ("charuco:6x4:0.04", "pattern"), ("chessboard:1x6:0.1", "cols"),
     ("chessboard:9x1001:0.1", "rows"), ("chessboard:9x6:0", "square_m"), ("chessboard:9x6:nan", "square_m"),
     ("chessboard:9x6:inf", "square_m"), ("charuco:6x4:0.04:0.05", "marker_m"), ("charuco:6x4:0.04:0.03:NOPE", "dictionary")],
)
def test_pattern_text_is_checked(text: str, key: str) -> None:
    with pytest.raises(ParamError) as err:
        PatternSpec.parse(text)
    assert err.value.key == key


def test_pattern_text_round_trips() -> None:
    for text in ("chessboard:9x6:0.025", "charuco:6x4:0.04:0.03:DICT_5X5_100"):
        spec = PatternSpec.parse(text)
        assert str(spec) == text and PatternSpec.parse(str(spec)) == spec
    assert PatternSpec.parse("charuco:6x4:0.04:0.03") == PatternSpec("charuco", 6, 4, 0.04, 0.03, "DICT_4X4_50")


def test_transform_file_that_is_not_text(tmp_path: Path) -> None:
    p = tmp_path / "t.yaml"
    p.write_bytes(b"T_L_P: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n# \xe9\n")
    with pytest.raises(BadInput, match=r"line 2, byte 0xe9"):
        read_transform_file(p)
    p.write_text("T_L_P: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]\n")
    assert read_transform_file(p)[2, 3] == 0.5


def test_numeric_warnings_become_one_line_texts() -> None:
    sink: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing may reach the warnings machinery outside
        with collect_numeric_warnings(sink, "f.csv"):
            np.log(np.zeros(3))
            np.log(np.zeros(2))  # the same message once
            np.mean(np.zeros(0))
    assert sink == ["f.csv: numerical warning: divide by zero encountered in log",
                    "f.csv: numerical warning: Mean of empty slice",
                    "f.csv: numerical warning: invalid value encountered in scalar divide"]
    with pytest.warns(UserWarning, match="kept"), collect_numeric_warnings(sink, "f.csv"):
        warnings.warn("kept", UserWarning, stacklevel=1)
    assert len(sink) == 3


def test_absurd_positions_are_bad_input() -> None:
    p = np.zeros((5, 3))
    check_positions("log.mcap", "/body", np.arange(5.0), p)
    p[3, 1] = -2e5
    with pytest.raises(BadInput, match=r"message index 3 .* 2e\+05 m") as err:
        check_positions("log.mcap", "/body", np.arange(5.0), p)
    assert (err.value.path, err.value.topic) == ("log.mcap", "/body")


def test_weak_fits_are_named() -> None:
    values = {"K_vz": 1.2, "K_phi": 1.0, "K_theta": 1.0, "tau_vz": TAU_BOUNDS[1], "tau_phi": 0.24, "tau_theta": TAU_BOUNDS[0],
              "A_x": 0.18, "A_y": 0.2}
    ci = dict.fromkeys(values, 1e-4) | {"A_y": 0.25}
    out = _weak_fits(values, ci)
    assert [w.split(" ")[0] for w in out] == ["tau_vz", "tau_theta", "A_y"]
    assert "bound of the fit" in out[0] and "too little" in out[2]
    assert _weak_fits(dict(values, tau_vz=0.3, tau_theta=0.2), dict(ci, A_y=0.01)) == []
    assert SysidParams(cutoff_hz=0.01, drag_cutoff_hz=0.01).cutoff_hz == 0.01
