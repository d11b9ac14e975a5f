"""Parameter dataclasses: validation where they are built, and the one loader every module uses.

Parameters are frozen dataclasses with the thesis's defaults that derive from
:class:`Params`. Each one is checked when it is built, whoever builds it (a YAML file,
``--set``, a flag, a library caller, :func:`dataclasses.replace`):

- the type of every field from its annotation: ``float`` (ints are taken and become
  floats), ``int`` (whole floats are taken), ``bool``, ``str``, ``Literal[...]`` (one of
  the choices), ``tuple[X, ...]`` / ``tuple[X, Y]`` (length and every element), ``X | None``
  and nested parameter dataclasses;
- numbers are finite unless their rule admits infinity, and NaN is never allowed;
- the range of every number in the class's ``LIMITS``, a mapping from field name to a rule:
  ``"any"`` (any finite value), ``"> 0"``, ``">= 0"``, ``"< 1"``, ``"<= 1"``, several joined by
  ``" and "``, or an interval ``"(0, 1]"`` / ``"[0, inf]"`` (a closed ``inf]`` admits infinity);
  on a tuple the rule applies to each element;
- cross-field rules in :meth:`Params.check` (``min < max``), which call :meth:`Params.require`.

A violation raises :class:`~mavtool.errors.ParamError` naming the key, the value and what is
allowed: a usage error (exit code 2).

A mapping (a YAML file or one section of it) overrides some of the defaults: missing keys
keep them, unknown keys are errors, lists become tuples, and a field whose type is itself a
parameter dataclass is built from a nested mapping.

Length: one module because the rule language, the field checks and the loaders share one
walk over a dataclass's annotations; split, each part would import the others' internals.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import os
import re
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, TypeVar

import numpy as np

from mavtool.errors import ParamError
from mavtool.io.yamlfile import load_yaml, yaml_scalar

P = TypeVar("P")

_NUM = r"[-+]?(?:inf|\d+(?:\.\d*)?(?:e[-+]?\d+)?|\.\d+(?:e[-+]?\d+)?)"
_INTERVAL = re.compile(rf"^([\[(])\s*({_NUM})\s*,\s*({_NUM})\s*([\])])$")
_BOUND = re.compile(rf"^(>=|<=|>|<)\s*({_NUM})$")


@dataclasses.dataclass(frozen=True)
class Rule:
    """A range of numbers: ``lo``/``hi`` with their openness; infinity only when closed on it."""

    text: str
    lo: float = -math.inf
    lo_open: bool = True
    hi: float = math.inf
    hi_open: bool = True

    def admits(self, x: float) -> bool:
        if math.isnan(x):
            return False
        if math.isinf(x) and not ((x > 0 and self.hi == math.inf and not self.hi_open)
                                  or (x < 0 and self.lo == -math.inf and not self.lo_open)):
            return False
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return above and below

    def describe(self) -> str:
        if self.text == "any":
            return "must be a finite number"
        if self.text.lstrip().startswith(("(", "[")):
            return f"must be in {self.text}"
        return f"must be {self.text}"


@functools.cache
def parse_rule(text: str) -> Rule:
    """The :class:`Rule` of a ``LIMITS`` string; ValueError for one this module cannot read."""
    rule = Rule(text)
    if text.strip() == "any":
        return rule
    for part in text.split(" and "):
        part = part.strip()
        m = _INTERVAL.match(part)
        if m:
            rule = dataclasses.replace(rule, lo=float(m[2]), lo_open=m[1] == "(", hi=float(m[3]), hi_open=m[4] == ")")
            continue
        m = _BOUND.match(part)
        if not m:
            raise ValueError(f"cannot read the parameter rule {text!r}")
        op, v = m[1], float(m[2])
        if op[0] == ">":
            rule = dataclasses.replace(rule, lo=v, lo_open=op == ">")
        else:
            rule = dataclasses.replace(rule, hi=v, hi_open=op == "<")
    return rule


class Params:
    """Base of the parameter dataclasses: every field is checked in ``__post_init__``.

    Subclasses are ``@dataclass(frozen=True)``, name the ranges of their numbers in ``LIMITS``
    and put rules that join fields into :meth:`check`.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {}

    def __post_init__(self) -> None:
        validate(self)

    def check(self) -> None:
        """Rules between fields; call :meth:`require` for each."""

    def require(self, ok: bool, key: str, allowed: str) -> None:
        """ParamError on ``key`` (its current value) with ``allowed`` unless ``ok``."""
        if not ok:
            raise ParamError(key, getattr(self, key, None), allowed)


_FIELD_TYPES: dict[type, dict[str, Any]] = {}


def field_types(cls: type) -> dict[str, Any]:
    """The resolved annotations of the fields of the dataclass ``cls`` (cached per class)."""
    out = _FIELD_TYPES.get(cls)
    if out is None:
        hints = typing.get_type_hints(cls)
        out = _FIELD_TYPES[cls] = {f.name: hints.get(f.name, Any) for f in dataclasses.fields(cls)}
    return out


def validate(obj: Any) -> None:
    """Check and normalise every field of the parameter dataclass ``obj``; ParamError on the first fault."""
    cls = type(obj)
    limits = getattr(cls, "LIMITS", {})
    for name, hint in field_types(cls).items():
        value = getattr(obj, name)
        rule = parse_rule(limits[name]) if name in limits else None
        fixed = check_value(name, value, hint, rule)
        if fixed is not value:
            object.__setattr__(obj, name, fixed)
    check = getattr(obj, "check", None)
    if callable(check):
        check()


def _is_real(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def check_value(key: str, value: Any, hint: Any, rule: Rule | None) -> Any:
    """``value`` checked against the annotation ``hint`` and ``rule``, normalised (int -> float, list -> tuple)."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1:
            return check_value(key, value, rest[0], rule)
        for a in rest:  # a union of several kinds: the first that takes the value
            try:
                return check_value(key, value, a, rule)
            except ParamError:
                continue
        raise ParamError(key, value, f"must be {' or '.join(_kind(a) for a in rest)}")
    if origin is typing.Literal:
        if not any(value == a and type(value) is type(a) for a in args):
            raise ParamError(key, value, "must be one of " + ", ".join(repr(a) for a in args))
        return value
    if hint is float:
        if not _is_real(value):
            raise ParamError(key, value, "must be a number")
        try:
            x = float(value)
        except OverflowError as exc:
            raise ParamError(key, value, "must be a finite number") from exc
        return _in_range(key, value, x, rule) if rule is not None or not math.isfinite(x) else x
    if hint is int:
        if isinstance(value, bool | np.bool_) or not _is_real(value):
            raise ParamError(key, value, "must be a whole number")
        try:
            whole = math.isfinite(float(value)) and float(value) == int(value)
        except OverflowError as exc:
            raise ParamError(key, value, rule.describe() if rule is not None else "must be a smaller number") from exc
        if not whole:
            raise ParamError(key, value, "must be a whole number")
        n = int(value)
        if rule is not None and not rule.admits(float(n)):
            raise ParamError(key, value, rule.describe())
        return n
    if hint is bool:
        if not isinstance(value, bool | np.bool_):
            raise ParamError(key, value, "must be true or false")
        return bool(value)
    if hint is str:
        if not isinstance(value, str):
            raise ParamError(key, value, "must be a string")
        return value
    if origin is tuple:
        if isinstance(value, str | bytes) or not isinstance(value, tuple | list | np.ndarray):
            raise ParamError(key, value, f"must be {_kind(hint)}")
        items = list(value)
        if len(args) == 2 and args[1] is Ellipsis:
            kinds = [args[0]] * len(items)
        else:
            if len(items) != len(args):
                raise ParamError(key, value, f"must be {_kind(hint)}")
            kinds = list(args)
        out = tuple(check_value(f"{key}[{i}]", v, k, rule) for i, (v, k) in enumerate(zip(items, kinds, strict=True)))
        return value if isinstance(value, tuple) and all(a is b for a, b in zip(out, value, strict=True)) else out
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, hint):
            raise ParamError(key, value, f"must be {hint.__name__} parameters")
        return value
    return value


def _in_range(key: str, raw: Any, x: float, rule: Rule | None) -> float:
    if rule is None:
        if not math.isfinite(x):
            raise ParamError(key, raw, "must be a finite number")
        return x
    if not rule.admits(x):
        raise ParamError(key, raw, rule.describe() if math.isfinite(x) or rule.text == "any"
                         else f"must be a finite number, {rule.text}")
    return x


def _kind(hint: Any) -> str:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is float:
        return "a number"
    if hint is int:
        return "a whole number"
    if hint is bool:
        return "true or false"
    if hint is str:
        return "a string"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_kind(args[0])}s"
        return f"a list of {len(args)} values"
    return getattr(hint, "__name__", str(hint))


def nested_params_type(hint: Any) -> tuple[type | None, bool]:
    """The dataclass of a field annotated ``D`` or ``D | None`` (else None), and whether None is allowed."""
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return hint, False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        rest = [a for a in args if a is not type(None)]
        if len(rest) == 1 and type(None) in args and isinstance(rest[0], type) and dataclasses.is_dataclass(rest[0]):
            return rest[0], True
    return None, False


def params_from_mapping(cls: type[P], m: Mapping[str, Any] | None) -> P:
    """``cls`` with the values of ``m``; ParamError naming the dotted key for unknown keys or bad values."""
    m = dict(m or {})
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    names = [f.name for f in dataclasses.fields(cls)]
    for k in m:
        if k not in names:
            raise ParamError(str(k), m[k], f"not a parameter of {cls.__name__} (known: {', '.join(names)})")
    for f in dataclasses.fields(cls):
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and f.init and f.name not in m:
            raise ParamError(f.name, None, f"is required by {cls.__name__}")
    hints = field_types(cls)
    kw: dict[str, Any] = {}
    for k, v in m.items():
        sub, optional = nested_params_type(hints.get(k))
        if sub is not None and not (optional and v is None):
            if v is not None and not isinstance(v, Mapping):
                raise ParamError(k, v, f"must be a mapping of {sub.__name__} parameters")
            try:
                kw[k] = params_from_mapping(sub, v)
            except ParamError as exc:
                raise exc.within(k) from exc
        else:
            kw[k] = tuple(v) if isinstance(v, list) else v
    return cls(**kw)


def params_from_document(cls: type[P], doc: Any, source: str | os.PathLike[str], prefix: str | None = None) -> P:
    """:func:`params_from_mapping` on a loaded document; a ParamError names ``source`` (and ``prefix``)."""
    if doc is None:
        doc = {}
    if not isinstance(doc, Mapping):
        raise ParamError(prefix or cls.__name__, doc, f"{cls.__name__} parameters must be a mapping", str(source))
    try:
        return params_from_mapping(cls, doc)
    except ParamError as exc:
        raise exc.within(prefix, str(source)) from exc


def params_from_yaml(cls: type[P], path: str | os.PathLike[str], section: str | None = None) -> P:
    """:func:`params_from_mapping` on a YAML file, or on one top-level ``section`` of it
    (a file without that section gives the defaults)."""
    doc = load_yaml(path) or {}
    if section is not None:
        if not isinstance(doc, Mapping):
            raise ParamError(section, doc, "parameters must be a YAML mapping of sections", str(path))
        doc = doc.get(section)
    return params_from_document(cls, doc, path, section)


def with_overrides(params: P, items: typing.Iterable[str], source: str = "--set") -> P:
    """``params`` with ``section.name=value`` (or ``name=value``) overrides; values are YAML scalars."""
    import yaml

    parsed: list[tuple[list[str], Any]] = []
    for item in items:
        key, sep, raw = item.partition("=")
        path = [k.strip() for k in key.split(".")]
        if not sep or not all(path):
            raise ParamError(item, item, "an override is key=value (e.g. detect.t_h=0.4)", source)
        try:
            value = yaml_scalar(raw)
        except (yaml.YAMLError, ValueError, TypeError, OverflowError, IndexError, KeyError, AttributeError, RecursionError):
            value = raw
        parsed.append((path, value))
    # in the given order; an override refused by a rule between fields (min <= max) is retried
    # after the others, so "--set a.min=6 --set a.max=10" works in either order
    out: Any = params
    while parsed:
        left, errors = [], []
        for path, value in parsed:
            try:
                out = _replace_path(out, path, value)
            except ParamError as exc:
                errors.append(exc)
                left.append((path, value))
        if len(left) == len(parsed):
            raise errors[0].within(None, source) from errors[0]
        parsed = left
    return typing.cast(P, out)


def _replace_path(obj: Any, path: list[str], value: Any) -> Any:
    names = [f.name for f in dataclasses.fields(obj)]
    head = path[0]
    if head not in names:
        raise ParamError(".".join(path), value, f"not a parameter of {type(obj).__name__} (known: {', '.join(names)})")
    if len(path) == 1:
        sub_hint, optional = nested_params_type(field_types(type(obj)).get(head))
        if sub_hint is not None and not (optional and value is None):
            if not isinstance(value, Mapping):
                raise ParamError(head, value, f"must be a mapping of {sub_hint.__name__} parameters")
            value = params_from_mapping(sub_hint, value)
        elif isinstance(value, list):
            value = tuple(value)
        return dataclasses.replace(obj, **{head: value})
    sub = getattr(obj, head)
    if not dataclasses.is_dataclass(sub):
        raise ParamError(".".join(path), value, f"{head} has no sub-parameters")
    try:
        return dataclasses.replace(obj, **{head: _replace_path(sub, path[1:], value)})
    except ParamError as exc:
        if exc.key.startswith(f"{head}."):
            raise
        raise exc.within(head) from exc


def param_classes() -> list[type[Params]]:
    """Every parameter class of the package (imports the modules that define them)."""
    import importlib
    import pkgutil

    import mavtool

    for mod in pkgutil.walk_packages(mavtool.__path__, "mavtool."):
        if mod.name.startswith(("mavtool.commands", "mavtool.cli")):
            continue
        importlib.import_module(mod.name)
    seen: list[type[Params]] = []
    stack: list[type[Params]] = [Params]
    while stack:
        sub: type[Params]
        for sub in stack.pop().__subclasses__():
            if sub not in seen:
                seen.append(sub)
                stack.append(sub)
    return sorted((c for c in seen if c.__module__.startswith("mavtool.")), key=lambda c: (c.__module__, c.__qualname__))


__all__ = [
    "Callable", "ParamError", "Params", "Rule", "check_value", "field_types", "load_yaml", "param_classes",
    "params_from_document", "params_from_mapping", "params_from_yaml", "parse_rule", "validate", "with_overrides",
]
