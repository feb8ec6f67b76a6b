"""Reading an MCAP file's records in order, past damage: `scan` is what `read_demo` reads a file with.

mcap's own stream reader stops at the first record it cannot read. A recording is worth more than that: a
chunk whose bytes were damaged (its CRC or its compression fails) is skipped and counted, and reading goes on
with the next record that is intact. When the damage hides where the next record starts (a flipped byte in a
record's length or opcode), the scan looks for the next chunk whose CRC checks (a damaged stretch cannot pass
for one), or for the summary section that the footer of a complete file points to. A file that simply ends
(a crash) ends the scan there, as before: everything up to the last whole record is read.
"""

from __future__ import annotations

import io
import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAGIC = b"\x89MCAP0\r\n"
_OPCODE_LENGTH = struct.Struct("<BQ")
_FOOTER_SIZE = 1 + 8 + 20
"""opcode, length, summary_start, summary_offset_start, summary_crc."""


class _Exact(io.BytesIO):
    """A record's bytes; a read past their end raises (mcap's reader would return the short read)."""

    def read(self, n: int | None = -1) -> bytes:
        from mcap.exceptions import EndOfFile

        data = super().read(n)
        if n is not None and n >= 0 and len(data) != n:
            raise EndOfFile()
        return data


@dataclass
class Scan:
    """What `scan` found besides the records: whether the file is whole, and the damage it read past."""

    complete: bool = False
    """A footer was read: the file was finished (it may still hold damaged stretches)."""
    damaged: list[tuple[int, int]] = field(default_factory=list)
    """(first byte, end byte) of every stretch skipped as damaged; a skipped chunk is one stretch."""
    end: int = 0
    """Byte after the last record read."""
    problem: str = ""
    """Why the scan stopped before a footer ("ends early", "not an MCAP file"), or empty."""


def scan(path: Path, state: Scan) -> Iterator[Any]:
    """The records of ``path`` in order (chunks broken up into their records); fills ``state`` meanwhile.

    Raises `InvalidMagic` (from mcap) when the file does not start like an MCAP file.
    """
    from mcap.exceptions import InvalidMagic

    with open(path, "rb") as f:
        size = f.seek(0, 2)
        if size == 0:
            raise InvalidMagic(b"")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            if buf[:len(MAGIC)] != MAGIC:
                raise InvalidMagic(buf[:len(MAGIC)])
            yield from _records(buf, size, state)


def _records(buf: Any, size: int, state: Scan) -> Iterator[Any]:
    from mcap.records import Footer

    pos = state.end = len(MAGIC)
    summary = _summary_start(buf, size)
    while True:
        if pos == size:
            state.problem = "ends early"  # no footer: the writer stopped (crash) after a whole record
            return
        parsed = _parse(buf, pos, size)
        if isinstance(parsed, _Bad):
            nxt = _resync(buf, pos + 1, size, summary)
            if nxt is None:
                if parsed.truncated:  # the file ends inside this record: cut short by a crash, not damaged
                    state.problem = "ends early"
                else:
                    state.problem = f"damaged from byte {pos} to the end ({parsed.why})"
                    state.damaged.append((pos, size))
                return
            state.damaged.append((pos, nxt))
            pos = nxt
            continue
        records, end = parsed
        yield from records
        pos = state.end = end
        if any(isinstance(r, Footer) for r in records):
            state.complete = True
            return


@dataclass
class _Bad:
    why: str
    truncated: bool = False


def _parse(buf: Any, pos: int, size: int) -> tuple[list, int] | _Bad:
    """The records of the record at ``pos`` (a chunk's inner records, checked against its CRC) and where the next
    one starts, or why it cannot be read."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import (
        Attachment,
        Channel,
        Chunk,
        DataEnd,
        Footer,
        Header,
        Message,
        Metadata,
        Schema,
        Statistics,
    )
    from mcap.stream_reader import breakup_chunk

    readers = {Opcode.HEADER: Header.read, Opcode.FOOTER: Footer.read, Opcode.SCHEMA: Schema.read,
               Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read, Opcode.METADATA: Metadata.read,
               Opcode.ATTACHMENT: Attachment.read, Opcode.DATA_END: DataEnd.read, Opcode.STATISTICS: Statistics.read}
    if pos + _OPCODE_LENGTH.size > size:
        return _Bad("a record header cut short", truncated=True)
    opcode, length = _OPCODE_LENGTH.unpack_from(buf, pos)
    start, end = pos + _OPCODE_LENGTH.size, pos + _OPCODE_LENGTH.size + length
    if end > size:
        return _Bad(f"a record of {length} bytes past the end of the file", truncated=True)
    if opcode not in Opcode._value2member_map_:
        return _Bad(f"unknown record opcode {opcode:#04x}")
    if opcode not in readers and opcode != Opcode.MESSAGE:  # indexes and statistics: nothing to read in them
        return [], end
    stream = ReadDataStream(_Exact(buf[start:end]))
    try:
        record = Message.read(stream, length) if opcode == Opcode.MESSAGE else readers[opcode](stream)
        if isinstance(record, Chunk):
            return breakup_chunk(record, validate_crc=True), end
    except Exception as exc:  # noqa: BLE001 - whatever damaged bytes raise (struct, EOF, zstd, CRC, UTF-8)
        return _Bad(f"{Opcode(opcode).name.lower()} record: {type(exc).__name__}: {exc}")
    return [record], end


def _resync(buf: Any, start: int, size: int, summary: int | None) -> int | None:
    """The next place after damage where reading can go on: a chunk that passes its CRC, or the summary section."""
    from mcap.opcode import Opcode

    chunk = bytes([Opcode.CHUNK])
    i = buf.find(chunk, start)
    while i >= 0 and (summary is None or i < summary):
        if _looks_like_a_chunk(buf, i, size) and not isinstance(_parse(buf, i, size), _Bad):
            return i
        i = buf.find(chunk, i + 1)
    return summary if summary is not None and summary >= start else None


_CHUNK_HEAD = struct.Struct("<BQQQQII")
"""opcode, length, message start and end time, uncompressed size, uncompressed CRC, compression name length."""


def _looks_like_a_chunk(buf: Any, pos: int, size: int) -> bool:
    """A cheap test before decompressing: the chunk's fields add up to its length, its compression is one mcap
    writes, and it carries a CRC (a CRC of 0 proves nothing, and a resync needs proof)."""
    if pos + _CHUNK_HEAD.size + 8 > size:
        return False
    _, length, _, _, _, crc, name = _CHUNK_HEAD.unpack_from(buf, pos)
    at = pos + _CHUNK_HEAD.size
    if crc == 0 or name > 4 or bytes(buf[at:at + name]) not in (b"", b"zstd", b"lz4") or at + name + 8 > size:
        return False
    data = struct.unpack_from("<Q", buf, at + name)[0]
    return length == _CHUNK_HEAD.size - _OPCODE_LENGTH.size + name + 8 + data and pos + 9 + length <= size


def _summary_start(buf: Any, size: int) -> int | None:
    """Where the summary section starts, from the footer of a finished file (None for a file cut short)."""
    from mcap.opcode import Opcode

    at = size - len(MAGIC) - _FOOTER_SIZE
    if at < len(MAGIC) or buf[size - len(MAGIC):size] != MAGIC:
        return None
    opcode, length = _OPCODE_LENGTH.unpack_from(buf, at)
    if opcode != Opcode.FOOTER or length != 20:
        return None
    start = struct.unpack_from("<Q", buf, at + _OPCODE_LENGTH.size)[0]
    return start if len(MAGIC) < start <= at else at  # no summary section: the footer itself
