"""``scan``: one walk over a log's top-level records that tells a whole file from a truncated
one (the end is missing: a crashed writer) and from a corrupt one (damage anywhere).

The walk skips chunk payloads (it reads them only to check the data-section CRC), validates
every length against the file size before reading, and raises :class:`CorruptLog` naming the
byte offset of the first record that cannot be what the format says. A record that runs past
the end of the file is a cut (truncated) only where a cut is possible: the file does not end
with a footer, and the record's own fields agree with its length.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, DataEnd, Footer, Header, MessageIndex, Metadata, Schema, Statistics

from ._records import (
    CHUNK_HEAD,
    DATA_END_RECORD_SIZE,
    FILE_TAIL_SIZE,
    FOOTER_BODY,
    FOOTER_CRC_PART,
    KNOWN_OPCODES,
    MAGIC,
    MESSAGE_INDEX_ENTRY_SIZE,
    MESSAGE_INDEX_HEAD,
    RECORD_HEAD,
    RECORD_HEAD_SIZE,
    SUMMARY_ONLY,
    SUMMARY_RECORDS,
    U32,
    U64,
    MalformedRecord,
    chunk_body_size,
    opcode_name,
    parse_record,
)

#: chunk compressions a reader may meet ("" is none)
COMPRESSIONS = ("zstd", "", "lz4")
#: a cut record longer than this is not a cut but a damaged length (our largest records are
#: chunks, whose length is checked field by field; metadata records are kilobytes)
_MAX_CUT_RECORD = 1 << 26
_CRC_BLOCK = 1 << 22
#: a chunk's fields before its payload fit in this (compression names are a few bytes)
_MAX_COMPRESSION_NAME = 16
_CHUNK_FIELDS_READ = CHUNK_HEAD.size + U32.size + _MAX_COMPRESSION_NAME + U64.size


class CorruptLog(Exception):
    """Damage in a log: a record that cannot be what the format says, a CRC mismatch, a
    length that disagrees with the file. ``offset``: the byte where it is."""

    def __init__(self, offset: int, what: str) -> None:
        super().__init__(f"corrupt at byte {offset}: {what}")
        self.offset = offset
        self.what = what


@dataclass
class ChunkRef:
    """Where a chunk is and what it holds (``channels`` None when its message indexes are
    missing, e.g. the last chunk of a crashed run)."""

    offset: int  # of the chunk record
    start: int
    end: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data_offset: int
    data_length: int
    channels: set[int] | None = None
    message_index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)


@dataclass
class Scan:
    """The file's top-level structure."""

    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    metadata_offsets: list[int] = field(default_factory=list)  # of each metadata record
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    footer: Footer | None = None
    has_summary: bool = False
    truncated: bool = False  # the end of the file is missing: the writer did not finish
    truncated_at: int | None = None
    data_end_at: int | None = None  # offset of the DataEnd record
    summary_crc_ok: bool | None = None  # None: no CRC written (or no summary)
    data_crc_ok: bool | None = None  # None: not checked or not written
    data_crc_checked: bool = False

    def check_data_crc(self) -> None:
        """Raise :class:`CorruptLog` if the data-section CRC was checked and does not match."""
        if self.data_crc_ok is False:
            raise CorruptLog(self.data_end_at or 0, "the data-section CRC does not match: damage before this byte")


def read_footer(f: BinaryIO, size: int) -> Footer | None:
    """The footer if the file ends with a well-formed footer record and the closing magic."""
    if size < len(MAGIC) + FILE_TAIL_SIZE:
        return None
    f.seek(size - FILE_TAIL_SIZE)
    data = f.read(FILE_TAIL_SIZE)
    opcode, length = RECORD_HEAD.unpack_from(data)
    if data[-len(MAGIC):] != MAGIC or opcode != Opcode.FOOTER or length != FOOTER_BODY.size:
        return None
    start, offset_start, crc = FOOTER_BODY.unpack_from(data, RECORD_HEAD_SIZE)
    return Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc)


def _summary_crc(summary: bytes, footer: Footer) -> int:
    part = FOOTER_CRC_PART.pack(Opcode.FOOTER, FOOTER_BODY.size, footer.summary_start, footer.summary_offset_start)
    return zlib.crc32(part, zlib.crc32(summary))


def _read(f: BinaryIO, offset: int, n: int) -> bytes:
    f.seek(offset)
    return f.read(n)


def _zeros_to_end(f: BinaryIO, pos: int, size: int) -> bool:
    """Whether the file holds only zero bytes from ``pos`` (a crashed writer's preallocated tail)."""
    f.seek(pos)
    while pos < size:
        block = f.read(min(_CRC_BLOCK, size - pos))
        if not block or block.count(0) != len(block):
            return False
        pos += len(block)
    return True


def _cut_is_plausible(f: BinaryIO, pos: int, opcode: int, length: int, size: int) -> bool:
    """A record at ``pos`` runs past the end of the file: whether a cut explains it (its own
    fields agree with its length) rather than a damaged length."""
    avail = _read(f, pos + RECORD_HEAD_SIZE, min(length, _CHUNK_FIELDS_READ))
    if opcode == Opcode.CHUNK:
        fixed = CHUNK_HEAD.size + U32.size
        if len(avail) < fixed:
            return True
        clen = U32.unpack_from(avail, CHUNK_HEAD.size)[0]
        if clen > _MAX_COMPRESSION_NAME:
            return False
        if len(avail) < fixed + clen + U64.size:
            return True
        try:
            comp = avail[fixed: fixed + clen].decode()
        except UnicodeDecodeError:
            return False
        dlen = U64.unpack_from(avail, fixed + clen)[0]
        return comp in COMPRESSIONS and chunk_body_size(comp, dlen) == length
    if opcode == Opcode.MESSAGE_INDEX:
        if len(avail) < MESSAGE_INDEX_HEAD.size:
            return True
        _, rlen = MESSAGE_INDEX_HEAD.unpack_from(avail)
        return MESSAGE_INDEX_HEAD.size + rlen == length and rlen % MESSAGE_INDEX_ENTRY_SIZE == 0
    return length <= _MAX_CUT_RECORD


def scan(f: BinaryIO, size: int, *, check_data_crc: bool = False) -> Scan:
    """Walk the top-level records from the start. A truncated file gives ``truncated`` (and
    everything before the cut); damage raises :class:`CorruptLog`. ``check_data_crc`` reads
    the chunk payloads too, to check the data-section CRC (``data_crc_ok``; the caller calls
    :meth:`Scan.check_data_crc` after it has checked the chunks, whose CRCs name a place)."""
    sc = Scan(size=size)
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise ValueError("not an MCAP file (bad magic)")
    tail = read_footer(f, size)  # a file that ends with a footer was not cut
    crc = zlib.crc32(MAGIC)
    pos = len(MAGIC)
    last_chunk: ChunkRef | None = None
    in_summary = False  # after DataEnd
    chunk_keys: dict[tuple[int, int, int, int], int] = {}  # a chunk's times, size and CRC -> its offset

    def corrupt(what: str, at: int | None = None) -> CorruptLog:
        return CorruptLog(pos if at is None else at, what)

    def cut() -> None:
        if tail is not None:
            raise corrupt("the records do not reach the footer at the end of the file")
        sc.truncated = True
        sc.truncated_at = pos

    while True:
        if pos == size:
            cut()
            break
        head = _read(f, pos, RECORD_HEAD_SIZE)
        if len(head) < RECORD_HEAD_SIZE:
            cut()
            break
        opcode, length = RECORD_HEAD.unpack(head)
        end = pos + RECORD_HEAD_SIZE + length
        if opcode not in KNOWN_OPCODES:
            if tail is None and _zeros_to_end(f, pos, size):
                cut()
                break
            raise corrupt(f"no record here ({opcode_name(opcode)})")
        if (opcode == Opcode.HEADER) != (pos == len(MAGIC)):
            raise corrupt("the file does not start with a header record" if pos == len(MAGIC)
                          else "a second header record")
        if in_summary and opcode not in SUMMARY_RECORDS and opcode != Opcode.FOOTER:
            raise corrupt(f"a {opcode_name(opcode)} record after the data section's end")
        if not in_summary and opcode in SUMMARY_ONLY:
            raise corrupt(f"a {opcode_name(opcode)} record in the data section")
        if end > size:
            if not _cut_is_plausible(f, pos, opcode, length, size):
                raise corrupt(f"a {opcode_name(opcode)} record of {length} bytes runs past the end of the "
                              f"{size}-byte file")
            cut()
            break
        if opcode == Opcode.CHUNK:
            if check_data_crc:
                data = _read(f, pos, RECORD_HEAD_SIZE + length)
                crc = zlib.crc32(data, crc)
                last_chunk = _chunk_ref(pos, data[RECORD_HEAD_SIZE: RECORD_HEAD_SIZE + _CHUNK_FIELDS_READ], length)
            else:
                last_chunk = _chunk_ref(pos, _read(f, pos + RECORD_HEAD_SIZE, min(length, _CHUNK_FIELDS_READ)),
                                        length)
            key = (last_chunk.start, last_chunk.end, last_chunk.uncompressed_size, last_chunk.uncompressed_crc)
            if key in chunk_keys:  # messages are logged once: the same chunk twice is a copy
                raise corrupt(f"the chunk repeats the chunk at byte {chunk_keys[key]}")
            chunk_keys[key] = pos
            sc.chunks.append(last_chunk)
            pos = end
            continue
        body = _read(f, pos + RECORD_HEAD_SIZE, length)
        try:
            record = parse_record(opcode, body)
        except MalformedRecord as exc:
            raise corrupt(str(exc)) from None
        if not in_summary and opcode != Opcode.DATA_END:
            crc = zlib.crc32(body, zlib.crc32(head, crc))
        if isinstance(record, Header):
            sc.header = record
        elif isinstance(record, Schema):
            sc.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            sc.channels.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            sc.metadata.append(record)
            sc.metadata_offsets.append(pos)
        elif isinstance(record, MessageIndex):
            # message indexes follow their chunk; they say which channels it holds
            if last_chunk is None:
                raise corrupt("a message index that follows no chunk")
            if last_chunk.channels is None:
                last_chunk.channels = set()
            last_chunk.channels.add(record.channel_id)
            last_chunk.message_index[record.channel_id] = record.records
        elif isinstance(record, DataEnd):
            in_summary = True
            sc.data_end_at = pos
            if check_data_crc and record.data_section_crc != 0:
                sc.data_crc_checked = True
                sc.data_crc_ok = record.data_section_crc == crc
        elif isinstance(record, Statistics):
            sc.statistics = record
        elif isinstance(record, ChunkIndex):
            sc.chunk_indexes.append(record)
        elif isinstance(record, Footer):
            _check_footer(f, sc, record, pos, end, tail, in_summary)
            if sc.truncated:
                sc.truncated_at = end
            break
        if opcode != Opcode.MESSAGE_INDEX:
            last_chunk = None
        pos = end
    return sc


def _chunk_ref(pos: int, body: bytes, length: int) -> ChunkRef:
    """A chunk's fields, from the start of its body; its lengths must add up to ``length``."""
    fixed = CHUNK_HEAD.size + U32.size
    if length < fixed + U64.size or len(body) < fixed:
        raise CorruptLog(pos, f"a chunk record of {length} bytes is too short")
    start, end, usize, ucrc = CHUNK_HEAD.unpack_from(body)
    clen = U32.unpack_from(body, CHUNK_HEAD.size)[0]
    if clen > _MAX_COMPRESSION_NAME or fixed + clen + U64.size > min(length, len(body)):
        raise CorruptLog(pos, f"a chunk's compression name of {clen} bytes does not fit in it")
    try:
        comp = body[fixed: fixed + clen].decode()
    except UnicodeDecodeError:
        raise CorruptLog(pos, "a chunk's compression name is not text") from None
    if comp not in COMPRESSIONS:
        raise CorruptLog(pos, f"a chunk with unknown compression {comp!r}")
    dlen = U64.unpack_from(body, fixed + clen)[0]
    if chunk_body_size(comp, dlen) != length:
        raise CorruptLog(pos, f"a chunk's payload length {dlen} disagrees with its record length {length}")
    data_offset = pos + RECORD_HEAD_SIZE + fixed + clen + U64.size
    return ChunkRef(offset=pos, start=start, end=end, uncompressed_size=usize, uncompressed_crc=ucrc,
                    compression=comp, data_offset=data_offset, data_length=dlen)


def _check_footer(f: BinaryIO, sc: Scan, footer: Footer, pos: int, end: int, tail: Footer | None,
                  in_summary: bool) -> None:
    """The footer record at ``pos``: it must follow DataEnd, point at the summary the walk
    went through, match the summary CRC, and be followed by the closing magic at the end."""
    sc.footer = footer
    if not in_summary:
        raise CorruptLog(pos, "a footer without a DataEnd record before it")
    if end + len(MAGIC) > sc.size:
        sc.truncated = True  # cut inside the closing magic
        return
    if end + len(MAGIC) < sc.size or tail is None:
        raise CorruptLog(end, "the footer is not followed by the closing magic at the end of the file")
    assert sc.data_end_at is not None
    summary_start = sc.data_end_at + DATA_END_RECORD_SIZE
    if footer.summary_start not in (0, summary_start) or (footer.summary_start == 0 and summary_start != pos):
        raise CorruptLog(pos, f"the footer's summary start {footer.summary_start} is not where the summary is "
                              f"({summary_start})")
    if footer.summary_offset_start and not summary_start <= footer.summary_offset_start <= pos:
        raise CorruptLog(pos, f"the footer's summary offset start {footer.summary_offset_start} is outside the "
                              "summary")
    sc.has_summary = footer.summary_start != 0
    if sc.has_summary and footer.summary_crc != 0:
        summary = _read(f, summary_start, pos - summary_start)
        sc.summary_crc_ok = _summary_crc(summary, footer) == footer.summary_crc
        if not sc.summary_crc_ok:
            raise CorruptLog(summary_start, "the summary-section CRC does not match")
    _check_chunk_indexes(sc, pos)


def _check_chunk_indexes(sc: Scan, summary_at: int) -> None:
    """The summary's chunk indexes must name the chunks the walk found."""
    if not sc.chunk_indexes:
        return
    found = {c.offset: c for c in sc.chunks}
    listed = {ci.chunk_start_offset for ci in sc.chunk_indexes}
    if listed != set(found) or len(sc.chunk_indexes) != len(sc.chunks):
        raise CorruptLog(summary_at, f"the summary's {len(sc.chunk_indexes)} chunk indexes do not name the "
                                     f"{len(sc.chunks)} chunks of the data section")
    if sc.statistics is not None and sc.statistics.chunk_count != len(sc.chunks):
        raise CorruptLog(summary_at, f"the statistics count {sc.statistics.chunk_count} chunks, the data section "
                                     f"holds {len(sc.chunks)}")
