"""A crash-safe ROS 2 MCAP writer: chunks are closed by time, so a killed writer loses at most
``flush_period`` seconds of messages."""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from cvmpc_ros.bags.format import EPISODE_METADATA
from cvmpc_ros.bags.typestore import msgdef, serialize
from cvmpc_ros.errors import CvmpcError


class BagError(CvmpcError):
    """A bag cannot be written or read; carries the file's path."""

    def __init__(self, message: str, path: str | Path | None = None):
        self.path = None if path is None else Path(path)
        super().__init__(f"{path}: {message}" if path is not None else message)


class BagWriter:
    """Write one ROS 2 MCAP file.

    Args:
        path: the ``.mcap`` file to create (must not exist: bags are never overwritten).
        flush_period: [s] wall time after which the open chunk is closed and fsync'ed.
        episode: string fields for the ``cvmpc_episode`` metadata record.
    """

    def __init__(self, path: str | Path, *, flush_period: float = 0.5, episode: dict[str, str] | None = None,
                 compression: bool = True):
        self.path = Path(path)
        if self.path.exists():
            raise BagError("exists already; bags are never overwritten", self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[bytes] = open(self.path, "xb")  # closed in close()
        self._w = Writer(self._f, chunk_size=4 * 1024 * 1024,
                         compression=CompressionType.ZSTD if compression else CompressionType.NONE)
        self._w.start(profile="ros2", library="cvmpc_ros")
        self._channels: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self.flush_period = float(flush_period)
        self._last_flush = time.monotonic()
        self.count = 0
        if episode:
            self._w.add_metadata(EPISODE_METADATA, {str(k): str(v) for k, v in episode.items()})
        self._closed = False

    def _channel(self, topic: str, msgtype: str) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            if self._types[topic] != msgtype:
                raise BagError(f"topic {topic} was {self._types[topic]}, now {msgtype}", self.path)
            return cid
        sid = self._schemas.get(msgtype)
        if sid is None:
            sid = self._w.register_schema(name=msgtype, encoding="ros2msg", data=msgdef(msgtype).encode())
            self._schemas[msgtype] = sid
        cid = self._w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid,
                                       metadata={"offered_qos_profiles": ""})
        self._channels[topic] = cid
        self._types[topic] = msgtype
        self._seq[cid] = 0
        return cid

    def write(self, topic: str, msgtype: str, cdr: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialised message (``log_time_ns``: when it was received / happened)."""
        if self._closed:
            raise BagError("write after close", self.path)
        cid = self._channel(topic, msgtype)
        self._seq[cid] += 1
        self._w.add_message(channel_id=cid, log_time=int(log_time_ns),
                            publish_time=int(publish_time_ns if publish_time_ns is not None else log_time_ns),
                            data=cdr, sequence=self._seq[cid])
        self.count += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_period:
            self.flush()

    def write_msg(self, topic: str, msgtype: str, msg: Any, log_time_ns: int) -> None:
        """Append a rosbags message object."""
        self.write(topic, msgtype, serialize(msg, msgtype), log_time_ns)

    def flush(self) -> None:
        """Close the open chunk and push it to disk (what a crash can no longer take)."""
        self._w.flush()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if self._closed:
            return
        self._w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        self._closed = True

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
