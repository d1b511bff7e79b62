"""Reading and writing rosbag2 (MCAP or sqlite3) without ROS, through rosbags."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from salt_common.typestore import get_typestore

SINGLE_FILE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}
COMPRESSIONS = ("none", "zstd")  # MCAP chunk compression; rosbags writes no lz4 chunks


def resolve_storage(path: str | Path, storage: str | None = None) -> str:
    """The storage plugin a bag at ``path`` is written with: ``storage``, else the one its
    suffix implies, else mcap; ValueError for an unknown one or a suffix that contradicts it."""
    path = Path(path)
    implied = SINGLE_FILE_SUFFIXES.get(path.suffix)
    storage = storage or implied or "mcap"
    if storage not in ("mcap", "sqlite3"):
        raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
    if implied and implied != storage:
        raise ValueError(f"{path}: suffix {path.suffix} does not match storage {storage}")
    return storage


class BagWriter:
    """rosbag2 writer that adds a connection the first time a topic is written.

    A path ending in ``.mcap`` or ``.db3`` gives a single storage file (written in a
    temporary rosbag2 folder beside it and renamed into place on close, so a killed
    writer never leaves a half-written file under the final name); any other path
    gives a rosbag2 folder with metadata.yaml.

    ``compression`` ('none' or 'zstd') compresses MCAP chunks; sqlite3 storage takes only 'none'.
    """

    def __init__(self, path: str | Path, storage: str | None = None, compression: str = "none"):
        self.path = Path(path)
        storage = resolve_storage(self.path, storage)
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(map(repr, COMPRESSIONS))} "
                             f"(lz4 is not written by rosbags), got {compression!r}")
        if storage == "sqlite3" and compression != "none":
            raise ValueError(f"{self.path}: sqlite3 storage has no compression (got {compression!r}); "
                             "use compression 'none', or MCAP storage for zstd chunks")
        self._single_file = self.path.suffix in SINGLE_FILE_SUFFIXES
        self._folder = self.path.with_name(self.path.name + ".partial") if self._single_file else self.path
        if self._single_file and self._folder.exists():
            shutil.rmtree(self._folder)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self._folder, version=9, storage_plugin=plugin)
        if compression == "zstd":
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            # STORAGE mode = the MCAP writer compresses each chunk (not whole files or messages).
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._connections: dict[str, Any] = {}
        self._store = get_typestore()
        self._closed = False

    def __enter__(self) -> BagWriter:
        self._writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        if self._single_file:
            (storage_file,) = [p for p in self._folder.iterdir() if p.suffix in SINGLE_FILE_SUFFIXES]
            os.replace(storage_file, self.path)
            shutil.rmtree(self._folder)

    def write(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        self.write_raw(topic, msgtype, stamp_ns, self.serialize(msg, msgtype))

    def serialize(self, msg: Any, msgtype: str) -> memoryview:
        """The CDR bytes ``write`` would store for ``msg``."""
        return self._store.serialize_cdr(msg, msgtype)

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, cdr: bytes | memoryview) -> None:
        connection = self._connections.get(topic)
        if connection is None:
            connection = self._writer.add_connection(topic, msgtype, typestore=self._store)
            self._connections[topic] = connection
        elif connection.msgtype != msgtype:
            raise ValueError(f"topic '{topic}' already written as {connection.msgtype}, not {msgtype}")
        self._writer.write(connection, int(stamp_ns), bytes(cdr))


MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagOpenError(ValueError):
    """A path that is not a readable rosbag2 (one sentence naming the file, for the user)."""


def open_reader(path: str | Path) -> AnyReader:
    """An opened AnyReader for a rosbag2 folder or a single .mcap/.db3 file; BagOpenError (naming
    the path and what is wrong) for anything rosbags cannot open."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"bag not found: {path}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        inside = sorted(p.name for p in path.iterdir() if p.suffix in SINGLE_FILE_SUFFIXES)
        hint = f"; give the storage file itself, e.g. {path / inside[0]}" if inside else ""
        raise BagOpenError(f"{path}: a rosbag2 folder needs a metadata.yaml, and this one has none{hint}")
    if path.is_file() and path.suffix not in SINGLE_FILE_SUFFIXES:
        raise BagOpenError(f"{path}: not a bag (expected a .mcap or .db3 file, or a rosbag2 folder "
                           "with metadata.yaml)")
    try:
        reader = AnyReader([path], default_typestore=get_typestore())
        reader.open()
    except Exception as error:  # rosbags raises its own errors and, for odd bytes, plain ones
        raise BagOpenError(f"{path}: not a readable rosbag2 ({_reason(error)})") from error
    return reader


def _reason(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def list_topics(path: str | Path) -> dict[str, str]:
    """topic -> message type of a bag."""
    reader = open_reader(path)
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


class BagDamage(list):
    """Problems met while salvaging a damaged bag (one readable sentence each)."""


def read_messages(path: str | Path, topics: list[str] | None = None, raw: bool = False,
                  damage: BagDamage | None = None) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, msgtype, log time in ns, message) in log-time order.

    With ``raw`` the message is the CDR bytes, which rclpy publishers accept unchanged.
    An MCAP file that rosbags refuses (truncated, corrupt chunk) is salvaged record by
    record: every readable message comes out and what was lost goes into ``damage``.
    """
    if is_damaged_mcap(path):
        damage = damage if damage is not None else BagDamage()
        for file in _mcap_files(path):
            yield from salvage_mcap(file, topics, raw, damage)
        return
    reader = open_reader(path)
    try:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for connection, stamp_ns, data in reader.messages(connections=connections):
            msg = data if raw else reader.deserialize(data, connection.msgtype)
            yield connection.topic, connection.msgtype, stamp_ns, msg
    finally:
        reader.close()


def is_damaged_mcap(path: str | Path) -> bool:
    """True for an MCAP bag (a single .mcap file, or a rosbag2 folder of them whose metadata.yaml
    reads) that the indexed reader cannot open: it is then salvaged record by record."""
    files = _mcap_files(path)
    if not files:
        return False
    try:
        open_reader(path).close()
    except Exception:
        return True
    return False


def _mcap_files(path: str | Path) -> list[Path]:
    """The .mcap files of a bag that can be salvaged without rosbags: the file itself, or a
    folder's files in metadata.yaml order ([] for anything else, a folder whose metadata.yaml
    does not read included: that is an error to report, not damage to work around)."""
    path = Path(path)
    if path.is_file():
        return [path] if path.suffix == ".mcap" else []
    metadata = path / "metadata.yaml"
    if not (path.is_dir() and metadata.is_file()):
        return []
    import yaml

    try:
        info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
        names = [str(name) for name in info.get("relative_file_paths") or []]
    except Exception:
        return []
    files = [path / Path(name).name for name in names if name.endswith(".mcap")]
    return [f for f in files if f.is_file()] or sorted(path.glob("*.mcap"))


def salvage_mcap(path: str | Path, topics: list[str] | None, raw: bool,
                 damage: BagDamage) -> Iterator[tuple[str, str, int, Any]]:
    """Stream an MCAP file's records without its index; skip chunks that fail to decode."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    store = get_typestore()
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    chunk_index = 0

    def handle(record: Any) -> Iterator[tuple[str, str, int, Any]]:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
        elif isinstance(record, Message) and record.channel_id in channels:
            topic, msgtype = channels[record.channel_id]
            if topics is None or topic in topics:
                if raw:
                    yield topic, msgtype, record.log_time, record.data
                else:
                    try:
                        yield topic, msgtype, record.log_time, store.deserialize_cdr(record.data, msgtype)
                    except Exception as error:
                        damage.append(f"{path}: message on '{topic}' at {record.log_time} ns "
                                      f"does not decode as {msgtype}: {error}")

    with open(path, "rb") as handle_file:
        if handle_file.read(8) != MCAP_MAGIC:
            raise BagOpenError(f"{path}: not an MCAP file (it does not start with the MCAP magic bytes)")
        handle_file.seek(0)
        stream = StreamReader(handle_file, emit_chunks=True, validate_crcs=False)
        good_offset = 8  # after the magic: where the last complete record ended
        try:
            for record in stream.records:
                good_offset = stream._stream.count
                if isinstance(record, Chunk):
                    chunk_index += 1
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except Exception as error:
                        damage.append(f"{path}: chunk {chunk_index} is corrupt ({type(error).__name__}: "
                                      f"{error}); its messages are skipped")
                        continue
                    for item in inner:
                        yield from handle(item)
                else:
                    yield from handle(record)
        except (McapError, ValueError, OSError, EOFError) as error:
            handle_file.seek(good_offset)
            salvaged = 0
            for item in _records_of_cut_chunk(handle_file.read()):
                for out in handle(item):
                    salvaged += 1
                    yield out
            damage.append(f"{path}: unreadable after chunk {chunk_index} ({type(error).__name__}: {error}); "
                          f"the bag is truncated or damaged there ({salvaged} messages saved from the cut chunk)")


def _records_of_cut_chunk(data: bytes) -> Iterator[Any]:
    """The complete records at the start of a chunk that was cut off (uncompressed chunks
    only: a cut compressed chunk cannot be decoded)."""
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Message, Schema

    kinds = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.MESSAGE: Message}
    if len(data) < 9 or data[0] != Opcode.CHUNK:
        return
    pos = 9 + 8 + 8 + 8 + 4  # opcode, length, start/end time, uncompressed size, crc
    if len(data) < pos + 4:
        return
    (name_length,) = struct.unpack_from("<I", data, pos)
    compression = data[pos + 4: pos + 4 + name_length]
    pos += 4 + name_length + 8  # compression string, records length
    if compression:
        return
    while pos + 9 <= len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        body = data[pos + 9: pos + 9 + length]
        if len(body) < length:
            return
        if opcode in kinds:
            import io

            kind = kinds[opcode]
            stream = ReadDataStream(io.BytesIO(body))
            yield kind.read(stream, length) if kind is Message else kind.read(stream)
        pos += 9 + length
