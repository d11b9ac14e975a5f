"""Decoding payloads with rosbags typestores, so that every log kind gives the same objects.

Message definitions come from the log (MCAP schemas, ROS 1 connection headers, rosbag2
message definitions); a default typestore (ROS 2 Humble / ROS 1 Noetic) fills the gaps
where a log carries no definition for a type.
"""

from __future__ import annotations

from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any

from mavtool.errors import BadInput
from mavtool.io.log_base import Decoder

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


@cache
def default_typestore(kind: str) -> Typestore:
    """Typestore with the standard message types: ROS 1 Noetic for 'ros1', ROS 2 Humble otherwise."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)


def _store_name(name: str) -> str:
    from mavtool.io.roles import normalize_msgtype

    return normalize_msgtype(name)


def typestore_from_schema(encoding: str, name: str, data: str) -> Typestore:
    """A typestore holding the types of one MCAP schema (ros1msg / ros2msg / ros2idl).

    Raises:
        ValueError: the schema does not parse or its encoding is not a ROS one.
    """
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    if encoding in ("ros1msg", "ros2msg"):
        types = get_types_from_msg(data, _store_name(name))
    elif encoding == "ros2idl":
        sep = "=" * 80 + "\n"
        types = {}
        if data.startswith(f"{sep}IDL: "):
            for part in data.split(sep)[1:]:
                types.update(get_types_from_idl(part.split("\n", 1)[1]))
        else:
            types.update(get_types_from_idl(data))
    else:
        raise ValueError(f"schema encoding {encoding!r} is not a ROS message definition")
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


@lru_cache(maxsize=256)
def cached_typestore(encoding: str, name: str, data: str) -> Typestore:
    """:func:`typestore_from_schema`, kept: logs that share definitions share the parsed types and
    the deserialisers rosbags generates for them (parsing and code generation cost far more than
    opening a small log). The stores are only read from."""
    return typestore_from_schema(encoding, name, data)


def connection_typestore(connection: Any) -> Typestore | None:
    """The (cached) typestore of a rosbags connection's own message definition; None when it has none
    or it does not parse (the default typestore then decodes)."""
    msgdef = getattr(connection, "msgdef", None)
    fmt = getattr(getattr(msgdef, "format", None), "name", "NONE")
    data = getattr(msgdef, "data", "")
    if fmt == "NONE" or not data:
        return None
    encoding = "ros2idl" if fmt == "IDL" else "ros2msg"
    try:
        return cached_typestore(encoding, str(connection.msgtype), str(data))
    except Exception:
        return None


def _failing(path: str, topic: str, problem: str) -> Decoder:
    def fail(raw: bytes) -> Any:
        raise BadInput(path, problem, topic)

    return fail


def make_decoder(
    path: str, topic: str, msgtype: str, message_encoding: str, store: Typestore | None, kind: str
) -> Decoder:
    """A decoder of ``msgtype`` payloads in ``message_encoding`` ('cdr' or 'ros1').

    ``store`` holds the log's definitions; the default typestore of ``kind`` is used for a
    type it lacks. Decoders that cannot work raise BadInput (naming file, topic, problem)
    when called, so that raw messages still stream.
    """
    if message_encoding not in ("cdr", "ros1"):
        return _failing(path, topic, f"cannot decode message encoding {message_encoding or 'none'!r}")
    if not msgtype:
        return _failing(path, topic, f"schemaless channel ({message_encoding}): no message definition to decode with")
    name = _store_name(msgtype)
    chosen = None
    for candidate in (store, default_typestore("ros1" if message_encoding == "ros1" else kind)):
        if candidate is not None:
            if msgtype in candidate.fielddefs:
                chosen, name = candidate, msgtype
                break
            if name in candidate.fielddefs:
                chosen = candidate
                break
    if chosen is None:
        return _failing(path, topic, f"no message definition for type {msgtype!r}")
    deserialize = chosen.deserialize_ros1 if message_encoding == "ros1" else chosen.deserialize_cdr

    def decode(raw: bytes) -> Any:
        try:
            return deserialize(raw, name)
        except Exception as exc:
            text = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise BadInput(path, f"cannot decode {msgtype} message: {text}", topic) from exc

    return decode
