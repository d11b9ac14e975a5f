"""Every file of the MCAP conformance suite reads with the records its JSON lists.

The JSON files are the upstream expected outputs of a streamed reader (foxglove/mcap
tests/conformance); each is compared with what ``open_log`` yields: message count,
per-topic counts, log times (in time order), channels' topics and metadata records.
"""

from __future__ import annotations

import json
import os
from collections import Counter
from pathlib import Path

import pytest

from mavtool.errors import BadInput
from mavtool.io.log import open_log


def _shared_data_dir() -> Path | None:
    """Where the shared data is (the same lookup as conftest's fixture), for parametrizing."""
    env = os.environ.get("MAVTOOL_SHARED_DATA")
    for c in ([Path(env)] if env else []) + [Path(__file__).resolve().parents[3] / "shared" / "data"]:
        if c.is_dir():
            return c
    return None


_DATA = _shared_data_dir()
_SUITE = _DATA / "logs" / "mcap_conformance" / "data" if _DATA else None
FILES = sorted(_SUITE.glob("*/*.mcap")) if _SUITE and _SUITE.is_dir() else []


def _expected(json_path: Path) -> dict:
    doc = json.loads(json_path.read_text())
    channels: dict[int, str] = {}
    metadata: dict[str, dict[str, str]] = {}
    messages: list[tuple[str, int, bytes]] = []
    for rec in doc["records"]:
        fields = dict((k, v) for k, v in rec["fields"])
        if rec["type"] == "Channel":
            channels[int(fields["id"])] = fields["topic"]
        elif rec["type"] == "Message":
            data = bytes(int(x) for x in fields["data"])
            messages.append((channels[int(fields["channel_id"])], int(fields["log_time"]), data))
        elif rec["type"] == "Metadata":
            metadata[fields["name"]] = dict(fields["metadata"])
    return {"topics": set(channels.values()), "messages": messages, "metadata": metadata}


def test_suite_present(shared_data: Path) -> None:
    assert len(FILES) == 416, "the conformance suite has 416 variants"


@pytest.mark.parametrize("path", FILES, ids=[f"{p.parent.name}/{p.stem}" for p in FILES])
def test_conformance_file(path: Path, shared_data: Path) -> None:
    want = _expected(path.with_suffix(".json"))
    with open_log(path) as log:
        got = [(m.topic, m.log_time_ns, bytes(m.raw)) for m in log.messages()]
        assert set(log.topics) == want["topics"]
        counts = Counter(t for t, _, _ in want["messages"])
        assert {name: t.count for name, t in log.topics.items()} == {name: counts.get(name, 0) for name in want["topics"]}
        assert log.metadata() == want["metadata"]
        for name, t in log.topics.items():
            times = [lt for tp, lt, _ in want["messages"] if tp == name]
            assert (t.first_ns, t.last_ns) == ((min(times), max(times)) if times else (None, None))
    assert len(got) == len(want["messages"])
    # time order: the log times sorted (stable), with the payloads as recorded
    assert [lt for _, lt, _ in got] == sorted(lt for _, lt, _ in want["messages"])
    assert sorted(got) == sorted(want["messages"])


def test_conformance_undecodable_payload_names_topic(shared_data: Path) -> None:
    path = shared_data / "logs/mcap_conformance/data/OneSchemalessMessage/OneSchemalessMessage.mcap"
    with open_log(path) as log:
        (msg,) = list(log.messages())
        with pytest.raises(BadInput) as err:
            msg.decode()
    assert "example" in str(err.value) and "text" in str(err.value)
