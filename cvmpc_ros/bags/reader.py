"""Reading episode bags, whole or salvaged, and rewriting a crashed bag into a complete one."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from cvmpc_ros.bags.typestore import deserialize
from cvmpc_ros.bags.writer import BagError, BagWriter


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    cdr: bytes

    def decode(self) -> Any:
        """The rosbags message object (CDR decoded with the Jazzy type store)."""
        return deserialize(self.cdr, self.msgtype)


@dataclass
class BagContents:
    path: Path
    messages: list[BagMessage] = field(default_factory=list)
    channels: dict[str, str] = field(default_factory=dict)  #: topic -> type
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False  #: the footer was read (False: truncated, salvaged)
    error: str = ""  #: why reading stopped early

    def topic(self, name: str) -> list[BagMessage]:
        return [m for m in self.messages if m.topic == name]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for m in self.messages:
            out[m.topic] = out.get(m.topic, 0) + 1
        return out


def read_bag(path: str | Path, *, topics: Iterable[str] | None = None, salvage: bool = False) -> BagContents:
    """Read every message of an MCAP bag in file order.

    Args:
        topics: keep only these (None: all).
        salvage: a truncated or corrupt bag gives the messages before the damage instead of an
            error (``complete`` is then False and ``error`` says what stopped it).

    Raises:
        BagError: naming the file, for a missing file, a non-MCAP file, or (without salvage) a
            truncated/corrupt one.
    """
    p = Path(path)
    if not p.is_file():
        raise BagError("no such bag file", p)
    want = set(topics) if topics is not None else None
    out = BagContents(path=p)
    schemas: dict[int, str] = {}
    chans: dict[int, tuple[str, str]] = {}
    with open(p, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    msgtype = schemas.get(rec.schema_id, "")
                    chans[rec.id] = (rec.topic, msgtype)
                    out.channels[rec.topic] = msgtype
                elif isinstance(rec, Message):
                    topic, msgtype = chans[rec.channel_id]
                    if want is None or topic in want:
                        out.messages.append(BagMessage(topic, msgtype, rec.log_time, rec.publish_time, rec.data))
                elif isinstance(rec, Metadata):
                    out.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    out.complete = True
        except (McapError, ValueError, KeyError, EOFError, OSError) as exc:
            kind = type(exc).__name__
            if not out.messages and not out.channels:
                raise BagError(f"not a readable MCAP file ({kind}: {exc})", p) from exc
            if not salvage:
                raise BagError(f"truncated or corrupt after {len(out.messages)} messages ({kind}); "
                               "'cvmpc bag recover' rewrites it, --salvage keeps its complete messages", p) from exc
            out.error = f"{kind}: {exc}"
    return out


def recover_bag(src: str | Path, dst: str | Path) -> BagContents:
    """Rewrite the readable part of ``src`` (e.g. after a crash) into a complete bag ``dst``.

    ``src`` is only read. Raises BagError if ``dst`` exists or is ``src``.
    """
    s, d = Path(src), Path(dst)
    if d.resolve() == s.resolve():
        raise BagError("the recovered bag must be a new file; the original is never modified", d)
    contents = read_bag(s, salvage=True)
    meta = contents.metadata.get("cvmpc_episode")
    with BagWriter(d, episode=meta) as w:
        for m in contents.messages:
            w.write(m.topic, m.msgtype, m.cdr, m.log_time_ns, m.publish_time_ns)
    return contents
