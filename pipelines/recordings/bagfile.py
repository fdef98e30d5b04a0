"""One way to read any bag: ROS 1 .bag, a ROS 2 bag folder (SQLite .db3 or MCAP), or a bare .db3 file.

rosbags reads ROS 1 bags and ROS 2 bag folders (those with metadata.yaml). A RealSense .db3 written by
librealsense is a lone SQLite file without metadata.yaml; it is read here straight from its `topics` and
`messages` tables. Messages are always streamed in log-time order, never loaded together.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from iiw.pipelines.errors import RecordingError

# What rosbags and SQLite raise for a file that is not a bag, truncated or corrupt; all become one RecordingError.
_FORMAT_ERRORS = (ValueError, KeyError, IndexError, EOFError, OSError, UnicodeDecodeError, struct.error, sqlite3.Error)


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    count: int


class BagSource:
    """An open bag. topics: name -> Topic. messages(names) yields (topic name, log time ns, deserialised message)."""

    def __init__(self, path: Path):
        self.path = path
        self.topics: dict[str, Topic] = {}

    def messages(self, names: Collection[str]) -> Iterator[tuple[str, int, object]]:
        raise NotImplementedError


def _typestore(ros2: bool):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)


class _AnySource(BagSource):
    def __init__(self, path: Path, reader):
        super().__init__(path)
        self.reader = reader
        for name, info in reader.topics.items():
            self.topics[name] = Topic(name, info.msgtype or "", int(info.msgcount))

    def messages(self, names):
        connections = [c for c in self.reader.connections if c.topic in names]
        if not connections:
            return
        for connection, timestamp, raw in self.reader.messages(connections=connections):
            yield connection.topic, int(timestamp), self.reader.deserialize(raw, connection.msgtype)


class _SqliteSource(BagSource):
    """A bare rosbag2 SQLite file: tables topics(id, name, type, serialization_format) and messages."""

    def __init__(self, path: Path, connection: sqlite3.Connection):
        super().__init__(path)
        self.connection = connection
        self.typestore = _typestore(ros2=True)
        self.ids: dict[str, int] = {}
        rows = connection.execute(
            "SELECT t.id, t.name, t.type, t.serialization_format, COUNT(m.id) FROM topics t "
            "LEFT JOIN messages m ON m.topic_id = t.id GROUP BY t.id"
        ).fetchall()
        for topic_id, name, msgtype, serialization, count in rows:
            if serialization != "cdr":
                raise RecordingError(path, f"topic {name} is serialised as {serialization!r}; IIW reads CDR")
            self.ids[name] = topic_id
            self.topics[name] = Topic(name, msgtype, int(count))

    def messages(self, names):
        wanted = {self.ids[n]: (n, self.topics[n].msgtype) for n in names if n in self.ids}
        if not wanted:
            return
        marks = ",".join("?" * len(wanted))
        cursor = self.connection.execute(
            f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) ORDER BY timestamp, id",
            list(wanted),
        )
        for topic_id, timestamp, data in cursor:
            name, msgtype = wanted[topic_id]
            yield name, int(timestamp), self.typestore.deserialize_cdr(bytes(data), msgtype)


def bag_kind(path: Path) -> str | None:
    """'ros1' for a .bag file, 'ros2' for a bag folder with metadata.yaml or a .db3/.mcap inside one,
    'db3' for a lone .db3 file; None for anything else."""
    if path.is_file() and path.suffix == ".bag":
        return "ros1"
    if path.is_dir() and (path / "metadata.yaml").is_file():
        return "ros2"
    if path.is_file() and path.suffix in (".db3", ".mcap"):
        return "ros2" if (path.parent / "metadata.yaml").is_file() else ("db3" if path.suffix == ".db3" else "mcap")
    return None


@contextmanager
def open_bag(path: Path) -> Iterator[BagSource]:
    """The bag at `path` opened for reading; RecordingError saying what is wrong if it cannot be read."""
    kind = bag_kind(path)
    if kind is None:
        raise RecordingError(
            path, "is not a ROS bag: expected a .bag file, a ROS 2 bag folder with metadata.yaml, or a .db3 file"
        )
    if kind == "mcap":
        raise RecordingError(
            path,
            "is an MCAP file without its metadata.yaml; rosbags reads MCAP inside a ROS 2 "
            "bag folder, so ingest the folder that holds it and its metadata.yaml",
        )
    try:
        if kind == "db3":
            connection = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
            try:
                yield _SqliteSource(path, connection)
            finally:
                connection.close()
            return
        from rosbags.highlevel import AnyReader

        target = path.parent if path.is_file() and kind == "ros2" else path
        with AnyReader([target], default_typestore=_typestore(ros2=kind == "ros2")) as reader:
            yield _AnySource(path, reader)
    except RecordingError:
        raise
    except Exception as error:  # noqa: BLE001 - rosbags has no common base; anything it raises means a bad file
        if not isinstance(error, _FORMAT_ERRORS) and type(error).__module__.split(".")[0] != "rosbags":
            raise
        detail = str(error).strip().rstrip(".") or type(error).__name__
        problem = f"cannot be read as a {kind.upper()} bag (corrupt or truncated?): {detail}"
        raise RecordingError(path, problem) from None
