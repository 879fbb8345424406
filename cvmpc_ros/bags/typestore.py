"""The ROS 2 Jazzy message types (definitions and CDR) from rosbags, without rclpy."""

from __future__ import annotations

from functools import lru_cache
from typing import Any


@lru_cache(maxsize=1)
def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@lru_cache(maxsize=64)
def msgdef(msgtype: str) -> str:
    """The ``ros2msg`` schema text of ``msgtype`` (with its dependencies), as ``ros2 bag`` writes it."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return str(text)


def serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype))


def deserialize(data: bytes, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)


def msg_class(msgtype: str) -> Any:
    """The rosbags dataclass for ``msgtype`` (e.g. 'std_msgs/msg/Float64')."""
    return typestore().types[msgtype]
