"""rosbag2 ``metadata.yaml``, versions 1 to 9, parsed into plain frozen records.

Version 1 (the 2018 pre-release layout) names each topic entry ``topic_and_type`` instead of
``topic_metadata``; version 9 writes ``offered_qos_profiles`` as a YAML list instead of a string.
Both are accepted. Newer versions are read as far as their keys are known.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.core.errors import BagError
from workbench.io.names import normalize_msgtype

__all__ = ["KNOWN_VERSIONS", "Rosbag2Metadata", "TopicMetadata", "read_metadata"]

KNOWN_VERSIONS = range(1, 10)
_NO_TIME = 2**63 - 1



@dataclass(frozen=True, slots=True)
class TopicMetadata:
    """One entry of ``topics_with_message_count`` (``msgtype`` normalised to ``pkg/msg/Type``)."""

    name: str
    msgtype: str
    serialization_format: str
    qos: str
    type_hash: str
    message_count: int


@dataclass(frozen=True, slots=True)
class Rosbag2Metadata:
    """What a rosbag2 ``metadata.yaml`` declares.

    ``start_ns`` / ``end_ns`` are the log times of the first and last message (``None`` when the bag
    declares no messages). ``compression_mode`` is lower case: ``""``, ``"file"``, ``"message"`` or
    ``"storage"``.
    """

    path: Path
    version: int
    storage_identifier: str
    relative_file_paths: tuple[str, ...]
    start_ns: int | None
    end_ns: int | None
    message_count: int
    topics: tuple[TopicMetadata, ...]
    compression_format: str
    compression_mode: str
    ros_distro: str


def _qos_text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    import yaml

    return yaml.safe_dump(value, default_flow_style=False)


def _int(mapping: Mapping[str, Any], *keys: str, default: int = 0) -> int:
    value: Any = mapping
    for key in keys:
        if not isinstance(value, Mapping) or key not in value:
            return default
        value = value[key]
    if value is None:
        return default
    return int(value)


def _topic(entry: Mapping[str, Any]) -> TopicMetadata:
    meta = entry.get("topic_metadata", entry.get("topic_and_type"))
    if not isinstance(meta, Mapping):
        msg = "a topics_with_message_count entry has neither topic_metadata nor topic_and_type"
        raise TypeError(msg)
    return TopicMetadata(
        name=str(meta["name"]),
        msgtype=normalize_msgtype(str(meta["type"])),
        serialization_format=str(meta.get("serialization_format") or ""),
        qos=_qos_text(meta.get("offered_qos_profiles")),
        type_hash=str(meta.get("type_description_hash") or ""),
        message_count=_int(entry, "message_count"),
    )


def read_metadata(path: Path) -> Rosbag2Metadata:
    """Parse the ``metadata.yaml`` at ``path``.

    Raises:
        BagError: the file cannot be read, is not YAML, or lacks a key every version has.
    """
    import yaml  # only rosbag2 directories have metadata.yaml: other bags skip its import

    loader: type[yaml.SafeLoader | yaml.CSafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        text = path.read_text(encoding="utf-8")
        document = yaml.load(text, Loader=loader)  # noqa: S506 - a safe loader
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        reason = str(err).replace("\n", " ")
        msg = f"{path}: metadata.yaml cannot be read: {reason}"
        raise BagError(msg) from err
    try:
        info = document["rosbag2_bagfile_information"]
        version = _int(info, "version")
        message_count = _int(info, "message_count")
        start = _int(info, "starting_time", "nanoseconds_since_epoch", default=_NO_TIME)
        duration = _int(info, "duration", "nanoseconds")
        topics = tuple(_topic(entry) for entry in info.get("topics_with_message_count") or ())
        files = info.get("relative_file_paths") or ()
        if not files and info.get("files"):
            files = [entry["path"] for entry in info["files"]]
        has_time = message_count > 0 and start != _NO_TIME
        return Rosbag2Metadata(
            path=path,
            version=version,
            storage_identifier=str(info.get("storage_identifier") or ""),
            relative_file_paths=tuple(str(name) for name in files),
            start_ns=start if has_time else None,
            end_ns=start + duration if has_time else None,
            message_count=message_count,
            topics=topics,
            compression_format=str(info.get("compression_format") or "").lower(),
            compression_mode=str(info.get("compression_mode") or "").lower(),
            ros_distro=str(info.get("ros_distro") or ""),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        msg = f"{path}: metadata.yaml is not rosbag2 metadata: {type(err).__name__}: {err}"
        raise BagError(msg.replace("\n", " ")) from err
