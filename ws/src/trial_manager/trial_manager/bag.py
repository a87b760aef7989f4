"""A rosbag2 bag in MCAP storage that survives a crash of its writer, and the recovery of one that did not close.

Writing (``BagWriter``): rosbags' rosbag2 ``Writer`` (it writes ``metadata.yaml`` and gives every topic its
message definition and type hash) over a storage of this module, ``FlushingMcap``: the ``mcap`` library's
writer with what rosbag2's MCAP plugin writes (profile ``ros2``, schemas ``ros2msg``, channels ``cdr`` with
``offered_qos_profiles`` and ``topic_type_hash``, the ``rosbag2`` metadata record at the end) and a
``flush`` that ends the open chunk and hands it to the file. A writer killed with SIGKILL leaves every chunk
it flushed: a streaming MCAP reader (``mcap.reader.NonSeekingReader``) reads them, up to the end of the file
(where it raises ``EndOfFile``: the summary, the footer and ``metadata.yaml`` are missing). While a bag is
open its writer holds an exclusive ``flock`` on the .mcap file; the kernel drops it when the writer dies.

Recovery (``recover_bags``): a bag folder whose .mcap has no footer, or that has no ``metadata.yaml``, and
whose .mcap nobody holds locked, was left by a writer that died. Its records are read in order, up to the
first that is damaged (chunk CRCs are checked), and written again as a complete bag (summary, footer,
``metadata.yaml``) in a temporary folder that then replaces the old files. A bag without ``/trial/result``
gets one: the JSON given (the reason), with ``recovered``, ``bag_path`` and ``last_message_ns``.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import warnings
from pathlib import Path
from typing import IO, Any, Iterator, cast

from ament_index_python.packages import get_package_share_directory
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapStreamWriter
from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

CHUNK_BYTES = 1 << 20  # a chunk closes at this size, or when flushed
MAGIC = b"\x89MCAP0\r\n"
FOOTER_BYTES = 1 + 8 + 20  # opcode, length, summary start, summary offset start, CRC
RESULT_TOPIC, RESULT_TYPE = "/trial/result", "std_msgs/msg/String"
INTERRUPTED = {"completed": False, "aborted": True,
               "message": "interrupted: the trial manager stopped during the trial; its bag was recovered"}

_TYPESTORE: Any = None


def typestore() -> Any:
    """Return the Jazzy type store plus this project's messages (parsed from the installed .msg files)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        store = get_typestore(Stores.ROS2_JAZZY)
        share = Path(get_package_share_directory("flocking_interfaces")) / "msg"
        types = {}
        for path in sorted(share.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"flocking_interfaces/msg/{path.stem}"))
        store.register(types)
        _TYPESTORE = store
    return _TYPESTORE


def result_bytes(summary: dict[str, Any]) -> bytes:
    """Return ``summary`` as JSON in a serialized std_msgs/String (CDR), the message of ``/trial/result``."""
    store = typestore()
    message = store.types[RESULT_TYPE](data=json.dumps(summary))
    return bytes(store.serialize_cdr(message, RESULT_TYPE))


def lock_file(stream: IO[bytes]) -> bool:
    """Take an exclusive flock on ``stream``'s file without waiting; False when another holds one."""
    try:
        fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


class FlushingMcap:
    """rosbags storage plugin: MCAP through ``mcap.writer.Writer``; ``flush`` writes the open chunk out."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        self.path = path / f"{path.name}.mcap"
        self.stream = self.path.open("xb")
        lock_file(self.stream)  # a new file: nobody else holds it
        self.mcap = McapStreamWriter(self.stream, chunk_size=CHUNK_BYTES, compression=CompressionType.NONE)
        self.mcap.start(profile="ros2", library="ld_flocking trial_manager (mcap, rosbags)")
        self.schemas: dict[str, int] = {}
        self.channels: dict[int, int] = {}

    def add_msgtype(self, connection: Connection) -> None:
        """Register the schema of ``connection``'s message type."""
        encoding = "ros2idl" if connection.msgdef.data.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
        self.schemas[connection.msgtype] = self.mcap.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode())

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        """Register ``connection``'s channel (its QoS and type hash in the channel metadata, as rosbag2 does)."""
        ext = cast(ConnectionExtRosbag2, connection.ext)
        metadata = {"offered_qos_profiles": offered_qos_profiles, "topic_type_hash": connection.digest}
        self.channels[connection.id] = self.mcap.register_channel(
            connection.topic, ext.serialization_format, self.schemas[connection.msgtype], metadata)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        """Add one message to the open chunk, logged and published at ``timestamp`` (ns)."""
        self.mcap.add_message(self.channels[connection.id], timestamp, bytes(data), timestamp)

    def flush(self) -> None:
        """End the open chunk (if it has messages) and write everything so far to the file."""
        self.mcap.flush()

    def close(self, version: int, metadata: str) -> None:
        """Write the rosbag2 metadata record, the summary and the footer; close the file (and its lock)."""
        self.mcap.flush()
        self.mcap.add_metadata("rosbag2", {"serialized_metadata": metadata})
        self.mcap.finish()
        self.stream.close()

    def abort(self) -> None:
        """Close the file as it is."""
        self.stream.close()


class BagWriter(Writer):
    """rosbags' rosbag2 writer (version 9, MCAP) over ``FlushingMcap``; ``flush`` makes the bag crash-safe so far."""

    STORAGE_PLUGINS = {StoragePlugin.MCAP: FlushingMcap}

    def __init__(self, path: Path) -> None:
        super().__init__(path, version=9, storage_plugin=StoragePlugin.MCAP)

    def flush(self) -> None:
        """Write every message so far to the file (a chunk of its own)."""
        if self.storage is not None:
            cast(FlushingMcap, self.storage).flush()


def mcap_complete(path: Path) -> bool:
    """Whether the MCAP file ``path`` ends with a footer and the closing magic (a writer closed it)."""
    try:
        with path.open("rb") as stream:
            size = stream.seek(0, os.SEEK_END)
            if size < 2 * len(MAGIC) + FOOTER_BYTES:
                return False
            stream.seek(-(FOOTER_BYTES + len(MAGIC)), os.SEEK_END)
            tail = stream.read()
    except OSError:
        return False
    return tail[0] == 0x02 and tail[-len(MAGIC):] == MAGIC


def bag_complete(folder: Path) -> bool:
    """Whether the bag ``folder`` was closed: ``metadata.yaml`` and every .mcap complete."""
    return (folder / "metadata.yaml").is_file() and all(mcap_complete(p) for p in folder.glob("*.mcap"))


def readable_records(stream: IO[bytes]) -> Iterator[Schema | Channel | Message]:
    """Yield the schemas, channels and messages of an MCAP stream in order, up to its first damaged record."""
    try:
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, (Schema, Channel, Message)):
                yield record
    except Exception:  # noqa: BLE001 (the end of what a killed writer left: EndOfFile, a cut record, a bad CRC)
        return


def _copy_records(source: IO[bytes], writer: BagWriter) -> tuple[set[str], int]:
    """Write what ``source`` holds into ``writer``; return the topics that have messages and the last log time."""
    store = typestore()
    schemas: dict[int, Schema] = {}
    connections: dict[int, Any] = {}
    topics: set[str] = set()
    last = 0
    for record in readable_records(source):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel) and record.schema_id in schemas:
            schema = schemas[record.schema_id]
            rihs01 = record.metadata.get("topic_type_hash") or store.hash_rihs01(schema.name)
            connections[record.id] = writer.add_connection(
                record.topic, schema.name, msgdef=schema.data.decode(), rihs01=rihs01,
                serialization_format=record.message_encoding)
        elif isinstance(record, Message) and record.channel_id in connections:
            connection = connections[record.channel_id]
            writer.write(connection, record.log_time, record.data)
            topics.add(connection.topic)
            last = max(last, record.log_time)
    return topics, last


def _rewrite(folder: Path, source: IO[bytes], temp: Path, result: dict[str, Any]) -> None:
    """Write the readable part of ``source`` as a complete bag ``temp/<name>``, then move it over ``folder``'s."""
    target = temp / folder.name
    writer = BagWriter(target)
    writer.open()
    try:
        topics, last = _copy_records(source, writer)
        if RESULT_TOPIC not in topics:
            known = [c for c in writer.connections if c.topic == RESULT_TOPIC]
            connection = known[0] if known else writer.add_connection(RESULT_TOPIC, RESULT_TYPE, typestore=typestore())
            summary = dict(result, recovered=True, bag_path=str(folder), last_message_ns=last or None)
            writer.write(connection, last or 0, result_bytes(summary))
    finally:
        writer.close()
    name = f"{folder.name}.mcap"
    os.replace(target / name, folder / name)
    for stale in folder.glob("*.mcap"):
        if stale.name != name:
            stale.unlink()
    os.replace(target / "metadata.yaml", folder / "metadata.yaml")


def recover_bag(folder: Path, result: dict[str, Any] | None = None) -> bool:
    """Make the bag ``folder`` complete if its writer died (see the module docstring); True if it was rewritten.

    A complete bag, a folder without .mcap and a bag whose writer still holds it are left alone.
    """
    mcaps = sorted(folder.glob("*.mcap"))
    if not mcaps or bag_complete(folder):
        return False
    with mcaps[0].open("rb") as source:
        if not lock_file(source):
            return False  # its writer is alive
        temp = folder.parent / f".{folder.name}.recovering"
        shutil.rmtree(temp, ignore_errors=True)
        temp.mkdir()
        try:
            _rewrite(folder, source, temp, INTERRUPTED if result is None else result)
        finally:
            shutil.rmtree(temp, ignore_errors=True)
    return True


def recover_bags(record_dir: Path | str, result: dict[str, Any] | None = None) -> list[Path]:
    """Recover every bag in ``record_dir`` that a dead writer left open; return their folders, oldest name first.

    ``result`` (default ``INTERRUPTED``) is the ``/trial/result`` JSON given to a recovered bag that has none.
    A bag that cannot be recovered is left as it is, with a warning (``warnings.warn``): nothing here stops
    a trial manager from starting.
    """
    root = Path(record_dir)
    if not root.is_dir():
        return []
    recovered = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        try:
            if recover_bag(folder, result):
                recovered.append(folder)
        except Exception as error:  # noqa: BLE001 (one broken bag must not stop the others, nor the start-up)
            warnings.warn(f"could not recover the bag {folder}: {error}", RuntimeWarning, stacklevel=2)
    return recovered
