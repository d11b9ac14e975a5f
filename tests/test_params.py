"""Every field of every parameter class refuses a bad value of each kind (issue 14).

The bad values come from each field's annotation (NaN, infinity, wrong types, unknown
choices, wrong lengths) and from the bounds the class declares in ``LIMITS``: a value just
outside each bound. Every number must have a declared range.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any

import pytest

from mavtool.errors import BadInput, ParamError
from mavtool.params import (
    Params,
    field_types,
    param_classes,
    params_from_mapping,
    params_from_yaml,
    parse_rule,
    with_overrides,
)

CLASSES = param_classes()


def _numeric(hint: Any) -> bool:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint in (int, float):
        return True
    if origin in (typing.Union, __import__("types").UnionType):
        return any(_numeric(a) for a in args if a is not type(None))
    if origin is tuple:
        return any(_numeric(a) for a in args if a is not Ellipsis)
    return False


def _strip_optional(hint: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, __import__("types").UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True  # noqa: UP007
    return hint, False


def _outside(rule_text: str, integer: bool) -> list[float]:
    """Values just outside each finite bound of a rule (and infinities it does not admit)."""
    r = parse_rule(rule_text)
    out: list[float] = []
    step = 1.0 if integer else None
    if math.isfinite(r.lo):
        d = step or max(abs(r.lo) * 1e-6, 1e-9)
        out.append(r.lo if r.lo_open else r.lo - d)
    if math.isfinite(r.hi):
        d = step or max(abs(r.hi) * 1e-6, 1e-9)
        out.append(r.hi if r.hi_open else r.hi + d)
    if not r.admits(math.inf):
        out.append(math.inf)
    if not r.admits(-math.inf):
        out.append(-math.inf)
    return out


def bad_values(cls: type, name: str, hint: Any) -> list[Any]:
    """Bad values of each kind for the field ``name`` of annotation ``hint``."""
    base, optional = _strip_optional(hint)
    origin = typing.get_origin(base)
    args = typing.get_args(base)
    limits = getattr(cls, "LIMITS", {})
    bad: list[Any] = [] if optional else [None]
    if base is float:
        bad += [math.nan, "abc", True, [1.0]]
        bad += _outside(limits[name], integer=False)
    elif base is int:
        bad += [1.5, "3", True, math.nan, math.inf]
        bad += _outside(limits[name], integer=True)
    elif base is bool:
        bad += ["yes", 1, 0.0]
    elif base is str:
        bad += [3, 1.5, ["a"]]
    elif origin is typing.Literal:
        bad += ["no-such-choice", 3, True]
    elif origin is tuple:
        elem = args[0]
        n = None if (len(args) == 2 and args[1] is Ellipsis) else len(args)
        bad += ["abc", 3.0]
        if n is not None:
            bad += [tuple([1.0] * (n + 1)), tuple([1.0] * (n - 1)) if n > 1 else ()]
        if elem in (float, int):
            example = list(getattr(cls(), name)) or [1.0]
            for v in [math.nan, "x", *_outside(limits[name], integer=elem is int)]:
                bad.append(tuple([v, *example[1:]]))
    elif isinstance(base, type) and dataclasses.is_dataclass(base):
        bad += ["x", 3]
    return bad


FIELD_CASES = [
    pytest.param(cls, name, hint, id=f"{cls.__name__}.{name}")
    for cls in CLASSES
    for name, hint in field_types(cls).items()
]


def test_every_parameter_class_is_found() -> None:
    names = {c.__name__ for c in CLASSES}
    assert {"EvalParams", "DetectParams", "TrackParams", "MpcParams", "SynthOptions", "AllanParams"} <= names


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_defaults_are_valid(cls: type[Params]) -> None:
    obj = cls()
    assert dataclasses.replace(obj) == obj


@pytest.mark.parametrize(("cls", "name", "hint"), FIELD_CASES)
def test_every_number_has_a_declared_range(cls: type, name: str, hint: Any) -> None:
    if _numeric(hint):
        assert name in cls.LIMITS, f"{cls.__name__}.{name} is a number without a LIMITS rule"
        parse_rule(cls.LIMITS[name])


@pytest.mark.parametrize(("cls", "name", "hint"), FIELD_CASES)
def test_every_field_refuses_bad_values(cls: type, name: str, hint: Any) -> None:
    default = cls()
    for value in bad_values(cls, name, hint):
        with pytest.raises(ParamError) as err:
            dataclasses.replace(default, **{name: value})
        assert err.value.key.split("[")[0].split(".")[0] in {f.name for f in dataclasses.fields(cls)}
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_yaml_errors_name_file_and_key(cls: type, tmp_path: Path) -> None:
    name, hint = next(iter(field_types(cls).items()))
    value = bad_values(cls, name, hint)[1] if len(bad_values(cls, name, hint)) > 1 else "bogus"
    p = tmp_path / "params.yaml"
    import yaml

    p.write_text(yaml.safe_dump({name: value if not isinstance(value, float) or math.isfinite(value) else str(value)}))
    with pytest.raises(ParamError) as err:
        params_from_yaml(cls, p)
    assert err.value.source == str(p)
    assert err.value.key.startswith(name)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_unknown_keys_are_refused(cls: type) -> None:
    with pytest.raises(ParamError, match="not a parameter"):
        params_from_mapping(cls, {"no_such_parameter": 1})


def test_yaml_that_is_not_text(tmp_path: Path) -> None:
    cls = Inner
    binary = tmp_path / "b.yaml"
    binary.write_bytes(bytes(range(256)))
    latin = tmp_path / "l.yaml"
    latin.write_bytes("gr\xfc\xdfe: 1\n".encode("latin-1"))
    for p in (binary, latin):
        with pytest.raises(BadInput, match="UTF-8"):
            params_from_yaml(cls, p)


def test_rules_read_as_written() -> None:
    r = parse_rule("(0, 1]")
    assert not r.admits(0.0) and r.admits(1.0) and r.admits(1e-9) and not r.admits(1.0 + 1e-12)
    assert not parse_rule("> 0").admits(math.inf)
    assert parse_rule("[0, inf]").admits(math.inf) and not parse_rule("[0, inf)").admits(math.inf)
    assert parse_rule("any").admits(-1e300) and not parse_rule("any").admits(math.nan)
    assert parse_rule(">= 2 and <= 5").admits(2) and not parse_rule(">= 2 and <= 5").admits(5.5)
    with pytest.raises(ValueError):
        parse_rule("positive")


@dataclasses.dataclass(frozen=True)
class Inner(Params):
    LIMITS: typing.ClassVar = {"x": "> 0"}
    x: float = 1.0


@dataclasses.dataclass(frozen=True)
class Outer(Params):
    inner: Inner = dataclasses.field(default_factory=Inner)


def test_overrides_name_the_dotted_key() -> None:
    assert with_overrides(Outer(), ["inner.x=2"]).inner.x == 2.0
    with pytest.raises(ParamError) as err:
        with_overrides(Outer(), ["inner.x=-1"])
    assert (err.value.key, err.value.value, err.value.source) == ("inner.x", -1, "--set")
    with pytest.raises(ParamError, match="not a parameter"):
        with_overrides(Outer(), ["inner.y=1"])
    with pytest.raises(ParamError, match="key=value"):
        with_overrides(Outer(), ["inner.x"])
    with pytest.raises(ParamError) as err:
        params_from_mapping(Outer, {"inner": {"x": "abc"}})
    assert err.value.key == "inner.x"


def test_yaml_values_are_checked(tmp_path: Path) -> None:
    p = tmp_path / "p.yaml"
    p.write_text("inner: {x: .nan}\n")
    with pytest.raises(ParamError) as err:
        params_from_yaml(Outer, p)
    assert (err.value.key, err.value.source) == ("inner.x", str(p))
    assert "finite" in str(err.value)
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ParamError, match="must be a mapping"):
        params_from_yaml(Outer, p)


@dataclasses.dataclass(frozen=True)
class NeedsRate(Params):
    LIMITS: typing.ClassVar = {"rate_hz": "> 0"}
    rate_hz: float


def test_a_required_field_missing_from_a_document() -> None:
    with pytest.raises(ParamError, match="rate_hz = None: is required by NeedsRate"):
        params_from_mapping(NeedsRate, {})
    assert params_from_mapping(NeedsRate, {"rate_hz": 200}).rate_hz == 200.0


def test_overrides_bound_by_a_rule_between_fields_apply_in_either_order() -> None:
    from mavtool.vio.params import VioParams

    for items in (["frontend.min_per_cell=6", "frontend.max_per_cell=10"],
                  ["frontend.max_per_cell=10", "frontend.min_per_cell=6"]):
        p = with_overrides(VioParams(), items)
        assert (p.frontend.min_per_cell, p.frontend.max_per_cell) == (6, 10)
    with pytest.raises(ParamError, match="min_per_cell"):
        with_overrides(VioParams(), ["frontend.min_per_cell=6"])
    with pytest.raises(ParamError, match="nope"):  # the failing override is named, not one that later applied
        with_overrides(VioParams(), ["frontend.min_per_cell=6", "frontend.nope=1", "frontend.max_per_cell=10"])
