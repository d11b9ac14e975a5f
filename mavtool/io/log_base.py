"""Types shared by the log readers: topic summaries, messages and the backend protocol."""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

#: decodes one serialized payload into a message object
Decoder = Callable[[bytes], Any]


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a log.

    Attributes:
        name: topic name.
        msgtype: ROS 2 style type name ('sensor_msgs/msg/Imu') for every log kind;
            the schema name as stored for non-ROS MCAP channels, '' for schemaless ones.
        count: number of messages.
        first_ns, last_ns: log (record) times of the first and last message, int ns;
            None for an empty topic.
        role: what mavtool recognised the topic as (see :mod:`mavtool.io.roles`).
    """

    name: str
    msgtype: str
    count: int
    first_ns: int | None
    last_ns: int | None
    role: str | None


@dataclass(frozen=True)
class Message:
    """One message as stored: topic, type, log (record) time in int ns, serialized payload."""

    topic: str
    msgtype: str
    log_time_ns: int
    raw: bytes
    _decoder: Decoder | None = field(default=None, repr=False, compare=False)
    _cache: list[Any] = field(default_factory=list, repr=False, compare=False)

    def decode(self) -> Any:
        """The decoded message (cached): rosbags-style dataclasses for ROS 1 and ROS 2 alike.

        Raises:
            BadInput: no decoder for the channel's encoding, or the payload does not parse.
        """
        if not self._cache:
            if self._decoder is None:
                from mavtool.errors import BadInput

                raise BadInput(None, "message cannot be decoded (no decoder)", self.topic)
            self._cache.append(self._decoder(self.raw))
        return self._cache[0]


class Backend(Protocol):
    """What a log reader implements."""

    kind: str

    def topic_infos(self) -> dict[str, TopicInfo]: ...

    def iter_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[Message]:
        """Messages in log-time order; ``start_ns`` and ``end_ns`` inclusive."""
        ...

    def metadata(self) -> dict[str, dict[str, str]]: ...

    def close(self) -> None: ...
