"""The recorder's logic without ROS: which topics, the bag of the open episode, its events.

The ``recorder`` node (:mod:`cvmpc_ros.nodes.recorder_node`) declares parameters, subscribes
(raw CDR) and serves the Trigger services; everything it decides lives here and is tested on a
fake clock: the topic list (:func:`parse_topics`, :func:`recorded_topics`: the ``source``
'operator' drops the simulator's ground truth ``/sim/*``), the file names (:func:`bag_path`), and
:class:`EpisodeRecorder`, which opens and closes one :class:`~cvmpc_ros.bags.writer.BagWriter`
per episode, writes the messages that arrive while one is open (counting the others), stamps the
``episode_start`` / ``slip`` / ``episode_stop`` events and flushes on a steady-clock tick.

Directory layout: one file per episode, nothing else::

    <output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap

with the local wall-clock time of the episode start and NNNN the episode counter of this
recorder run (0000, 0001, ...; skipped forward if such a file exists: bags are never
overwritten). Each bag's ``cvmpc_episode`` metadata record holds the non-empty ``metadata.*``
values read when the episode starts (``object``, ``seed``, ``start``, ``goal``, ``source``,
``controller``), ``source`` defaulting to 'recorder'.

Crash safety: :class:`~cvmpc_ros.bags.writer.BagWriter` closes and fsyncs its chunks every
``flush_period`` of wall time, and :meth:`EpisodeRecorder.tick` (a steady-clock timer of the node)
flushes whatever was written since its last tick, so a killed recorder (``kill -9``, power loss)
loses at most about ``flush_period`` seconds of messages even when the topics go quiet. A bag cut
off that way is read with ``read_bag(path, salvage=True)`` or rewritten into a complete new bag
with ``cvmpc bag recover``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cvmpc_ros.bags import messages as M
from cvmpc_ros.bags.format import EVENT_SLIP, EVENT_START, EVENT_STOP, EVENT_TOPIC, TOPICS
from cvmpc_ros.bags.writer import BagWriter
from cvmpc_ros.errors import ConfigError, InputError

#: The episode metadata fields the recorder takes from its ``metadata.<field>`` parameters.
METADATA_FIELDS = ("object", "seed", "start", "goal", "source", "controller")

#: Where the demonstrations come from: the simulator (ground truth on ``/sim/*``) or an operator
#: watching a real arm (no ``/sim/*``; slips only from ``~/mark_slip``).
SOURCES = ("sim", "operator")

#: The simulator's ground-truth topics (absent on a real robot).
SIM_PREFIX = "/sim/"


def split_type(type_name: str) -> tuple[str, str, str]:
    """(package, kind, name) of a type name 'pkg/msg/Name' (or 'pkg/Name': kind 'msg').

    Raises:
        InputError: not two or three parts.
    """
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise InputError(f"message type must be 'pkg/msg/Name', got '{type_name}'")


def normalize_type(type_name: str) -> str:
    """'pkg/Name' -> 'pkg/msg/Name' (bags store the three-part form)."""
    parts = type_name.strip().split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else type_name.strip()


def parse_topics(entries: Sequence[str]) -> list[tuple[str, str]]:
    """(topic, type) of each ``topics`` entry: a name of the episode-bag format, or 'NAME:TYPE'.

    Raises:
        InputError: an unknown topic without a type, or a topic listed twice.
    """
    out: list[tuple[str, str]] = []
    for e in entries:
        e = str(e).strip()
        if not e:
            continue
        if ":" in e:
            topic, typ = (s.strip() for s in e.split(":", 1))
            typ = normalize_type(typ)
        elif e in TOPICS or "/" + e in TOPICS:
            topic = e
            typ = TOPICS.get(e) or TOPICS["/" + e]
        else:
            raise InputError(f"topic '{e}' is not an episode-bag topic ({', '.join(TOPICS)}); "
                             "give its type as 'NAME:pkg/msg/Type'")
        if any(t == topic for t, _ in out):
            raise InputError(f"topic '{topic}' is listed twice")
        out.append((topic, typ))
    return out


def default_topics() -> list[str]:
    """Every topic of an episode bag but the recorder's own events (written directly)."""
    return [t for t in TOPICS if t != EVENT_TOPIC]


def is_sim_topic(topic: str) -> bool:
    """``/sim/...`` (also written without the leading slash)."""
    return ("/" + topic.lstrip("/")).startswith(SIM_PREFIX)


def recorded_topics(entries: Sequence[str], source: str) -> tuple[list[tuple[str, str]], list[str]]:
    """(topic, type) to subscribe, and the ``/sim/*`` topics left out for ``source`` 'operator'.

    The recorder's own events topic is never subscribed (its events go into the bag directly).

    Raises:
        ConfigError: ``source`` not in :data:`SOURCES`.
        InputError: a bad ``topics`` entry (:func:`parse_topics`).
    """
    if source not in SOURCES:
        raise ConfigError(f"source must be one of {', '.join(SOURCES)}, got '{source}'", field="source")
    keep: list[tuple[str, str]] = []
    dropped: list[str] = []
    for topic, typ in parse_topics(entries):
        if topic in (EVENT_TOPIC, EVENT_TOPIC.lstrip("/")):
            continue
        if source == "operator" and is_sim_topic(topic):
            dropped.append(topic)
            continue
        keep.append((topic, typ))
    return keep, dropped


def bag_path(output_dir: Path, prefix: str, counter: int, wall_time: float | None = None) -> Path:
    """``<output_dir>/<prefix>_<YYYYmmdd-HHMMSS>_<NNNN>.mcap`` (local time)."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(time.time() if wall_time is None else wall_time))
    return output_dir / f"{prefix}_{stamp}_{counter:04d}.mcap"


def metadata_text(value: Any) -> str:
    """A parameter value as a metadata string (arrays: comma-separated)."""
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return ",".join(str(v) for v in value)
    return str(value)


def episode_metadata(values: dict[str, Any]) -> dict[str, str]:
    """The non-empty ``metadata.*`` values as strings, ``source`` defaulting to 'recorder'."""
    meta = {k: metadata_text(v) for k, v in values.items() if v is not None and metadata_text(v)}
    meta.setdefault("source", "recorder")
    return meta


class RawSink:
    """A raw-subscription callback that knows its topic (set once subscribed) and type."""

    def __init__(self, write: Callable[[str, str, bytes], None], typ: str) -> None:
        self.write, self.typ, self.topic = write, typ, ""

    def __call__(self, data: bytes) -> None:
        self.write(self.topic, self.typ, data)


@dataclass(frozen=True)
class RecorderConfig:
    """Where and how the recorder writes."""

    output_dir: Path = Path("bags")  #: relative: to the working directory
    prefix: str = "episode"
    flush_period: float = 0.5  #: [s] wall time between chunk flushes: the most a crash loses

    def __post_init__(self) -> None:
        if not 0.01 <= self.flush_period <= 3600.0:
            raise ConfigError(f"flush_period must be in [0.01, 3600] s, got {self.flush_period}",
                              field="flush_period")
        if not self.prefix or "/" in self.prefix:
            raise ConfigError(f"prefix must be a non-empty file name part, got '{self.prefix}'", field="prefix")


class EpisodeRecorder:
    """One bag per episode: open, write, mark, close (no ROS).

    Args:
        cfg: output directory, prefix, flush period.
        now_ns: the node clock [ns] (simulation time with ``use_sim_time``): log times and event
            stamps.
        wall_time: local wall-clock time [s] for the file names.
    """

    def __init__(self, cfg: RecorderConfig, now_ns: Callable[[], int],
                 wall_time: Callable[[], float] = time.time) -> None:
        self.cfg = cfg
        self.now_ns = now_ns
        self.wall_time = wall_time
        self.writer: BagWriter | None = None
        self.counter = 0  #: the next episode's NNNN
        self.n_dropped = 0  #: messages that came while no episode was open
        self.last_event_ns = 0  #: [ns] the stamp of the newest event
        self._flushed_count = 0

    @property
    def open(self) -> bool:
        return self.writer is not None

    def write(self, topic: str, typ: str, data: bytes) -> None:
        """A received message (raw CDR), logged at ``now_ns()``; dropped (counted) outside episodes."""
        if self.writer is None:
            self.n_dropped += 1
            return
        self.writer.write(topic, typ, bytes(data), self.now_ns())

    def event(self, kind: str) -> tuple[int, Any]:
        """Write an event (std_msgs/Header, ``frame_id`` = kind) stamped now into the open bag;
        returns (stamp [ns], the rosbags Header) for the caller to publish."""
        assert self.writer is not None
        ns = self.now_ns()
        self.last_event_ns = ns
        msg = M.header(ns, kind)
        self.writer.write_msg(EVENT_TOPIC, TOPICS[EVENT_TOPIC], msg, ns)
        return ns, msg

    def start(self, metadata: dict[str, str]) -> Path:
        """Open the next bag (the caller closes an open one first) and write ``episode_start``.

        Raises:
            BagError / OSError: the file cannot be created.
        """
        assert self.writer is None, "stop the open episode first"
        path = bag_path(self.cfg.output_dir, self.cfg.prefix, self.counter, self.wall_time())
        while path.exists():  # bags are never overwritten
            self.counter += 1
            path = bag_path(self.cfg.output_dir, self.cfg.prefix, self.counter, self.wall_time())
        self.writer = BagWriter(path, flush_period=self.cfg.flush_period, episode=metadata)
        self.counter += 1
        self.event(EVENT_START)
        self.writer.flush()  # the header, metadata and start event are on disk at once
        self._flushed_count = self.writer.count
        return path

    def mark_slip(self) -> int:
        """The operator's slip label now; returns its stamp [ns]. Requires an open episode."""
        return self.event(EVENT_SLIP)[0]

    def stop(self) -> tuple[Path, int]:
        """Write ``episode_stop`` and close the bag; (path, message count)."""
        assert self.writer is not None
        self.event(EVENT_STOP)
        w, self.writer = self.writer, None
        w.close()
        return w.path, w.count

    def tick(self) -> bool:
        """The steady-clock flush: push what was written since the last one; whether it did."""
        w = self.writer
        if w is None or w.count == self._flushed_count:
            return False
        w.flush()
        self._flushed_count = w.count
        return True


def stamp_text(ns: int) -> str:
    """'sec.nanosec' of a stamp [ns]."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"
