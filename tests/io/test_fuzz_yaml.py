"""Fuzzing the YAML parameter loaders: ``load_yaml`` + ``params_from_document`` (and
``params_from_yaml`` with a section) for every parameter class (``param_classes()``).

Each seed is the YAML of a class's defaults; mutations replace values with wrong types and
special values (.nan, .inf, 1e400, a 400-digit integer, lists, maps, tags, aliases,
self-referencing anchors, a billion-laughs structure, deep nesting), drop / repeat / indent
lines, truncate, flip bytes, and re-encode the text (Latin-1, UTF-16, a BOM). Only
:class:`~mavtool.errors.BadInput` (the file) or :class:`~mavtool.errors.ParamError` (a value)
may come out, each one line; what is accepted is an instance that validates again.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtool.errors import BadInput, ParamError
from mavtool.params import load_yaml, param_classes, params_from_document
from tests.io import fuzzing

FUZZ = settings(max_examples=300, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def target() -> Iterator[fuzzing.YamlTarget]:
    with fuzzing.scratch_dir() as scratch, fuzzing.memory_ceiling(1 << 30):
        yield fuzzing.YamlTarget(fuzzing.yaml_seeds(), scratch)


def _has_defaults(cls: type) -> bool:
    try:
        cls()
    except TypeError:  # a class with required fields (reached as a nested field of another)
        return False
    return True


def test_every_parameter_class_has_a_seed(target: fuzzing.YamlTarget) -> None:
    covered = {s.context["cls"] for s in target.seeds}
    assert covered == {c for c in param_classes() if _has_defaults(c)}
    for seed in target.seeds:
        assert target.run(seed, fuzzing.Case(seed.data)) == fuzzing.ACCEPTED, seed.name


@FUZZ
@given(data=st.data())
def test_mutated_parameter_documents_load_or_give_documented_errors(target: fuzzing.YamlTarget,
                                                                    data: st.DataObject) -> None:
    seed = data.draw(st.sampled_from(target.seeds), label="seed")
    ops = data.draw(fuzzing.ops_strategy(seed), label="ops")
    assert target.run(seed, fuzzing.apply_ops(seed, ops)) in (fuzzing.ACCEPTED, fuzzing.REJECTED)


@pytest.mark.parametrize(
    "value",
    ["1" + "0" * 400, "-1" + "0" * 400, "!!int 1.5", "!!float x", fuzzing.BOMB, "!!python/object:os.system",
     "2001-12-14", "&x [*x]", "{}", "~"],
)
def test_hostile_values_give_one_line(tmp_path: Path, value: str) -> None:
    """Each value for every field of three parameter classes (floats, ints, tuples, nested
    parameters, literals): a load or a documented error of one short line. The alias bomb is
    10^10 references to ten lists: an error message that spelt out its repr would need 50 GB
    (a MemoryError under the ceiling here)."""
    import dataclasses

    from mavtool.detect.params import DetectParams
    from mavtool.metrics.trajectory_eval import EvalParams
    from mavtool.sim.scene import SensorRig

    p = tmp_path / "p.yaml"
    with fuzzing.memory_ceiling(1 << 30):
        for cls in (EvalParams, DetectParams, SensorRig):
            for f in dataclasses.fields(cls):
                p.write_text(f"{f.name}: {value}\n")
                try:
                    params_from_document(cls, load_yaml(p), p)
                except (BadInput, ParamError) as exc:
                    fuzzing.one_line(exc)
                    assert len(str(exc)) < 1000


@pytest.mark.parametrize("encoding", ["latin-1", "utf-16"])
def test_text_in_another_encoding_is_bad_input(tmp_path: Path, encoding: str) -> None:
    p = tmp_path / "p.yaml"
    p.write_bytes("name: é\n".encode(encoding))
    with pytest.raises(BadInput, match="not a UTF-8 text file"):
        load_yaml(p)
