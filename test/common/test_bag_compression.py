"""BagWriter's compression option: zstd MCAP chunks, refusals that say why."""

from __future__ import annotations

from pathlib import Path

import pytest

from salt_common.bag import BagWriter, read_messages, resolve_storage
from salt_common.typestore import msg_class

STRING = "std_msgs/msg/String"


def write_bag(path: Path, **kwargs: str) -> None:
    with BagWriter(path, **kwargs) as writer:
        for index in range(20):
            writer.write("/text", STRING, 1_000 + index, msg_class(STRING)(data="salt " * 200))


def chunk_compressions(path: Path) -> set[str]:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as handle:
        return {r.compression for r in StreamReader(handle, emit_chunks=True).records if isinstance(r, Chunk)}


@pytest.mark.parametrize(("compression", "chunks"), [("zstd", {"zstd"}), ("none", {""})])
def test_mcap_chunks_follow_the_option(tmp_path: Path, compression: str, chunks: set[str]) -> None:
    bag = tmp_path / "text.mcap"
    write_bag(bag, compression=compression)
    assert chunk_compressions(bag) == chunks
    messages = list(read_messages(bag))
    assert len(messages) == 20 and messages[0][3].data == "salt " * 200


def test_zstd_is_smaller_and_default_is_uncompressed(tmp_path: Path) -> None:
    write_bag(tmp_path / "plain.mcap")
    write_bag(tmp_path / "zstd.mcap", compression="zstd")
    assert chunk_compressions(tmp_path / "plain.mcap") == {""}
    assert (tmp_path / "zstd.mcap").stat().st_size < (tmp_path / "plain.mcap").stat().st_size / 2


def test_zstd_rosbag2_folder(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    write_bag(folder, compression="zstd")
    (storage_file,) = folder.glob("*.mcap")
    assert chunk_compressions(storage_file) == {"zstd"}
    assert len(list(read_messages(folder))) == 20


@pytest.mark.parametrize("compression", ["lz4", "gzip", "ZSTD", ""])
def test_unknown_compression_is_refused(tmp_path: Path, compression: str) -> None:
    with pytest.raises(ValueError, match="compression must be one of 'none', 'zstd'"):
        BagWriter(tmp_path / "x.mcap", compression=compression)
    assert not list(tmp_path.iterdir())  # refused before anything is written


def test_sqlite3_takes_only_none(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="sqlite3 storage has no compression"):
        BagWriter(tmp_path / "x.db3", compression="zstd")
    with pytest.raises(ValueError, match="sqlite3 storage has no compression"):
        BagWriter(tmp_path / "folder", storage="sqlite3", compression="zstd")
    write_bag(tmp_path / "ok.db3", compression="none")
    assert len(list(read_messages(tmp_path / "ok.db3"))) == 20


def test_resolve_storage() -> None:
    assert resolve_storage("a.mcap") == "mcap" and resolve_storage("a.db3") == "sqlite3"
    assert resolve_storage("folder") == "mcap" and resolve_storage("folder", "sqlite3") == "sqlite3"
    with pytest.raises(ValueError, match="does not match storage"):
        resolve_storage("a.mcap", "sqlite3")
    with pytest.raises(ValueError, match="storage must be"):
        resolve_storage("a.bag", "rosbag1")
