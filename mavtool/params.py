"""Parameter dataclasses from mappings and YAML files: the one loader every module uses.

Parameters are frozen dataclasses with the thesis's defaults. A mapping (a YAML file or one
section of it) overrides some of them: missing keys keep their defaults, unknown keys are
errors, lists become tuples, and a field whose type is itself a parameter dataclass is
built from a nested mapping.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from mavtool.errors import BadInput

P = TypeVar("P")


def params_from_mapping(cls: type[P], m: Mapping[str, Any] | None) -> P:
    """``cls`` with the values of ``m``; ValueError for unknown keys or a value of the wrong shape."""
    m = dict(m or {})
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(m) - names
    if unknown:
        raise ValueError(f"unknown {cls.__name__} parameter(s): {', '.join(sorted(unknown))}")
    hints = typing.get_type_hints(cls)
    kw: dict[str, Any] = {}
    for k, v in m.items():
        sub = hints.get(k)
        if isinstance(sub, type) and dataclasses.is_dataclass(sub):
            if v is not None and not isinstance(v, Mapping):
                raise ValueError(f"{cls.__name__}.{k} must be a mapping of {sub.__name__} parameters")
            kw[k] = params_from_mapping(sub, v)
        else:
            kw[k] = tuple(v) if isinstance(v, list) else v
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ValueError(f"{cls.__name__}: {exc}") from None


def load_yaml(path: str | os.PathLike[str]) -> Any:
    """The document in the YAML file ``path``; BadInput when it cannot be read or parsed."""
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except OSError as exc:
        raise BadInput(path, f"cannot read parameters ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise BadInput(path, f"not valid YAML: {str(exc).splitlines()[0]}") from None


def params_from_document(cls: type[P], doc: Any, source: str | os.PathLike[str]) -> P:
    """:func:`params_from_mapping` on a loaded document; BadInput naming ``source`` when it is wrong."""
    if doc is None:
        doc = {}
    if not isinstance(doc, Mapping):
        raise BadInput(source, f"{cls.__name__} parameters must be a mapping")
    try:
        return params_from_mapping(cls, doc)
    except ValueError as exc:
        raise BadInput(source, str(exc)) from None


def params_from_yaml(cls: type[P], path: str | os.PathLike[str], section: str | None = None) -> P:
    """:func:`params_from_mapping` on a YAML file, or on one top-level ``section`` of it
    (a file without that section gives the defaults)."""
    doc = load_yaml(path) or {}
    if section is not None:
        if not isinstance(doc, Mapping):
            raise BadInput(path, "parameters must be a YAML mapping of sections")
        doc = doc.get(section)
    return params_from_document(cls, doc, path)
