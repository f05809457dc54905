"""``scan``: one walk over a log's top-level records that tells a whole file from a truncated
one (the end is missing: a crashed writer) and from a corrupt one (damage anywhere).

The walk skips chunk payloads (it reads them only to check the data-section CRC), validates
every length against the file size before reading, and raises :class:`CorruptLog` naming the
byte offset of the first record that cannot be what the format says. A record that runs past
the end of the file is a cut (truncated) only where a cut is possible: the file does not end
with a footer, and the record's own fields agree with its length.
"""

from __future__ import annotations

import mmap
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO

from mcap.opcode import Opcode
from mcap.records import Channel, DataEnd, Footer, Header, Metadata, Schema, Statistics

from ._records import (
    CHUNK_HEAD,
    CHUNK_INDEX_HEAD,
    DATA_END_RECORD_SIZE,
    FILE_TAIL_SIZE,
    FOOTER_BODY,
    FOOTER_CRC_PART,
    KNOWN_OPCODES,
    MAGIC,
    MESSAGE_INDEX_ENTRY,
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
    message_index: dict[int, bytes] = field(default_factory=dict)  # channel -> its index entries, packed

    def index_entries(self, channel_id: int) -> list[tuple[int, int]]:
        """(log_time, offset in the uncompressed chunk) of a channel's messages in this chunk."""
        return list(MESSAGE_INDEX_ENTRY.iter_unpack(self.message_index.get(channel_id, b"")))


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
    metadata_ends: list[int] = field(default_factory=list)
    statistics: Statistics | None = None
    chunk_index_offsets: list[int] = field(default_factory=list)  # the summary's chunk indexes: chunk offsets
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


def read_footer(buf: mmap.mmap, size: int) -> Footer | None:
    """The footer if the file ends with a well-formed footer record and the closing magic."""
    if size < len(MAGIC) + FILE_TAIL_SIZE:
        return None
    data = buf[size - FILE_TAIL_SIZE: size]
    opcode, length = RECORD_HEAD.unpack_from(data)
    if data[-len(MAGIC):] != MAGIC or opcode != Opcode.FOOTER or length != FOOTER_BODY.size:
        return None
    start, offset_start, crc = FOOTER_BODY.unpack_from(data, RECORD_HEAD_SIZE)
    return Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc)


def _summary_crc(summary: bytes, footer: Footer) -> int:
    part = FOOTER_CRC_PART.pack(Opcode.FOOTER, FOOTER_BODY.size, footer.summary_start, footer.summary_offset_start)
    return zlib.crc32(part, zlib.crc32(summary))


def _read(buf: mmap.mmap, offset: int, n: int) -> bytes:
    return buf[offset: offset + n]


def _zero_tail_start(buf: mmap.mmap, size: int) -> int:
    """Where the run of zero bytes that ends the file starts (``size`` if the last byte is not zero)."""
    end = size
    while end > 0:
        block = buf[max(0, end - _CRC_BLOCK): end]
        kept = len(block.rstrip(b"\0"))
        if kept:
            return end - len(block) + kept
        end -= len(block)
    return 0


def _message_index(pos: int, body: bytes) -> tuple[int, bytes]:
    """A MessageIndex body: (channel id, packed entries); the walk meets one per channel per
    chunk, the entries are unpacked when asked for (:meth:`ChunkRef.index_entries`)."""
    if len(body) < MESSAGE_INDEX_HEAD.size:
        raise CorruptLog(pos, "a malformed MESSAGE_INDEX record (too short)")
    channel_id, rlen = MESSAGE_INDEX_HEAD.unpack_from(body)
    if MESSAGE_INDEX_HEAD.size + rlen != len(body) or rlen % MESSAGE_INDEX_ENTRY_SIZE:
        raise CorruptLog(pos, f"a MESSAGE_INDEX record of {len(body)} bytes holds {rlen} bytes of entries")
    return channel_id, body[MESSAGE_INDEX_HEAD.size:]


def _chunk_index_offset(pos: int, body: bytes) -> int:
    """The chunk offset a ChunkIndex names (after its start and end times; the rest is not used)."""
    if len(body) < CHUNK_INDEX_HEAD.size:
        raise CorruptLog(pos, "a malformed CHUNK_INDEX record (too short)")
    return CHUNK_INDEX_HEAD.unpack_from(body)[2]




def _cut_is_plausible(f: mmap.mmap, pos: int, opcode: int, length: int, size: int) -> bool:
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


def scan(file: BinaryIO, size: int, *, check_data_crc: bool = False) -> Scan:
    """Walk the top-level records from the start. A truncated file gives ``truncated`` (and
    everything before the cut); damage raises :class:`CorruptLog`. ``check_data_crc`` reads
    the chunk payloads too, to check the data-section CRC (``data_crc_ok``; the caller calls
    :meth:`Scan.check_data_crc` after it has checked the chunks, whose CRCs name a place).
    The file is mapped, not read: the CRC runs over the mapped pages without a copy."""
    if size < len(MAGIC):
        raise ValueError("not an MCAP file (shorter than the magic)")
    with mmap.mmap(file.fileno(), size, access=mmap.ACCESS_READ) as buf:
        view = memoryview(buf)
        try:
            return _Walk(buf, view, size, check_data_crc).run()
        finally:
            view.release()


class _Walk:
    """One walk over the top-level records: where it is (``pos``, and ``end``, where the record
    at ``pos`` ends), the running data-section CRC, and the chunk the message indexes that
    follow belong to."""

    def __init__(self, f: mmap.mmap, view: memoryview, size: int, check_data_crc: bool) -> None:
        self.f, self.view, self.size, self.check_data_crc = f, view, size, check_data_crc
        self.sc = Scan(size=size)
        self.tail: Footer | None = None  # a file that ends with a footer was not cut
        self.crc = zlib.crc32(MAGIC)
        self.pos = len(MAGIC)
        self.end = self.pos
        self.last_chunk: ChunkRef | None = None
        self.in_summary = False  # after DataEnd
        self.chunk_keys: dict[tuple[int, int, int, int], int] = {}  # a chunk's times, size and CRC -> its offset

    def run(self) -> Scan:
        """Every record from the first to the footer, or to where the file is cut."""
        if self.f[: len(MAGIC)] != MAGIC:
            raise ValueError("not an MCAP file (bad magic)")
        self.tail = read_footer(self.f, self.size)
        while True:
            self.end = self.pos + RECORD_HEAD_SIZE
            try:
                if not self._record():
                    break
            except CorruptLog:
                if not self._zero_tail_explains():
                    raise
                self._cut()
                break
        return self.sc

    def _corrupt(self, what: str) -> CorruptLog:
        return CorruptLog(self.pos, what)

    def _cut(self) -> None:
        """The file ends at ``pos``, inside or before a record: truncated, unless it ends with a footer."""
        if self.tail is not None:
            raise self._corrupt("the records do not reach the footer at the end of the file")
        self.sc.truncated = True
        self.sc.truncated_at = self.pos
        _drop_zero_tail(self.sc, _zero_tail_start(self.f, self.size))

    def _zero_tail_explains(self) -> bool:
        """Whether the damage at ``pos`` is the zero-filled tail a crash can leave: zeros from
        inside this record to the end of the file (the chunks they reach are dropped)."""
        zeros_at = _zero_tail_start(self.f, self.size)
        # a length past the end is explained by zeros only if they start in the record's fields
        reach = self.end if self.end <= self.size else self.pos + RECORD_HEAD_SIZE + _CHUNK_FIELDS_READ
        return self.tail is None and zeros_at != self.size and zeros_at <= reach + len(MAGIC)

    def _record(self) -> bool:
        """Take the record at ``pos`` and move past it; False when the walk ends there (a cut,
        or the footer)."""
        head = _read(self.f, self.pos, RECORD_HEAD_SIZE)  # short (or empty) at the end of the file
        if len(head) < RECORD_HEAD_SIZE:
            self._cut()
            return False
        opcode, length = RECORD_HEAD.unpack(head)
        self.end = self.pos + RECORD_HEAD_SIZE + length
        self._check_place(opcode)
        if self.end > self.size:
            if not _cut_is_plausible(self.f, self.pos, opcode, length, self.size):
                raise self._corrupt(f"a {opcode_name(opcode)} record of {length} bytes runs past the end of the "
                                    f"{self.size}-byte file")
            self._cut()
            return False
        if opcode == Opcode.CHUNK:
            self._chunk(length)
        else:
            body = _read(self.f, self.pos + RECORD_HEAD_SIZE, length)
            if not self.in_summary and opcode != Opcode.DATA_END:
                self.crc = zlib.crc32(body, zlib.crc32(head, self.crc))
            if opcode == Opcode.MESSAGE_INDEX:
                self._message_index(body)
            elif opcode == Opcode.CHUNK_INDEX:
                self.sc.chunk_index_offsets.append(_chunk_index_offset(self.pos, body))
                self.last_chunk = None
            elif not self._parsed(opcode, body):
                return False
        self.pos = self.end
        return True

    def _check_place(self, opcode: int) -> None:
        """A known record where the format allows it: the header first and only there, summary
        records after DataEnd, data records before it."""
        if opcode not in KNOWN_OPCODES:
            raise self._corrupt(f"no record here ({opcode_name(opcode)})")
        first = self.pos == len(MAGIC)
        if (opcode == Opcode.HEADER) != first:
            raise self._corrupt("the file does not start with a header record" if first else "a second header record")
        if self.in_summary and opcode not in SUMMARY_RECORDS and opcode != Opcode.FOOTER:
            raise self._corrupt(f"a {opcode_name(opcode)} record after the data section's end")
        if not self.in_summary and opcode in SUMMARY_ONLY:
            raise self._corrupt(f"a {opcode_name(opcode)} record in the data section")

    def _chunk(self, length: int) -> None:
        """A chunk: its fields (the payload is read only for the data-section CRC), once."""
        if self.check_data_crc:
            self.crc = zlib.crc32(self.view[self.pos: self.end], self.crc)
        chunk = _chunk_ref(self.pos, _read(self.f, self.pos + RECORD_HEAD_SIZE, min(length, _CHUNK_FIELDS_READ)),
                           length)
        key = (chunk.start, chunk.end, chunk.uncompressed_size, chunk.uncompressed_crc)
        if key in self.chunk_keys:  # messages are logged once: the same chunk twice is a copy
            raise self._corrupt(f"the chunk repeats the chunk at byte {self.chunk_keys[key]}")
        self.chunk_keys[key] = self.pos
        self.sc.chunks.append(chunk)
        self.last_chunk = chunk

    def _message_index(self, body: bytes) -> None:
        """Message indexes follow their chunk; they say which channels it holds."""
        if self.last_chunk is None:
            raise self._corrupt("a message index that follows no chunk")
        channel_id, entries = _message_index(self.pos, body)
        if self.last_chunk.channels is None:
            self.last_chunk.channels = set()
        self.last_chunk.channels.add(channel_id)
        self.last_chunk.message_index[channel_id] = entries

    def _parsed(self, opcode: int, body: bytes) -> bool:
        """Any other record, parsed and kept; False at the footer (the end of the walk)."""
        try:
            record = parse_record(opcode, body)
        except MalformedRecord as exc:
            raise self._corrupt(str(exc)) from None
        sc = self.sc
        if isinstance(record, Header):
            sc.header = record
        elif isinstance(record, Schema):
            sc.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            sc.channels.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            sc.metadata.append(record)
            sc.metadata_offsets.append(self.pos)
            sc.metadata_ends.append(self.end)
        elif isinstance(record, DataEnd):
            self.in_summary = True
            sc.data_end_at = self.pos
            if self.check_data_crc and record.data_section_crc != 0:
                sc.data_crc_checked = True
                sc.data_crc_ok = record.data_section_crc == self.crc
        elif isinstance(record, Statistics):
            sc.statistics = record
        elif isinstance(record, Footer):
            _check_footer(self.f, sc, record, self.pos, self.end, self.tail, self.in_summary)
            if sc.truncated:
                sc.truncated_at = self.end
            return False
        self.last_chunk = None
        return True


def _drop_zero_tail(sc: Scan, zeros_at: int) -> None:
    """A cut file that ends with zeros: the chunks and metadata records the zeros reach may be
    the unwritten tail a crash leaves, not data; they are left out (a chunk that happens to end
    in a zero byte is lost with them: the file is truncated anyway)."""
    if zeros_at >= sc.size:
        return
    sc.chunks = [c for c in sc.chunks if c.data_offset + c.data_length <= zeros_at]
    keep = [k for k, e in enumerate(sc.metadata_ends) if e <= zeros_at]
    sc.metadata = [sc.metadata[k] for k in keep]
    sc.metadata_offsets = [sc.metadata_offsets[k] for k in keep]
    sc.metadata_ends = [sc.metadata_ends[k] for k in keep]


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


def _check_footer(f: mmap.mmap, sc: Scan, footer: Footer, pos: int, end: int, tail: Footer | None,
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
    if not sc.chunk_index_offsets:
        return
    if sorted(sc.chunk_index_offsets) != [c.offset for c in sc.chunks]:
        raise CorruptLog(summary_at, f"the summary's {len(sc.chunk_index_offsets)} chunk indexes do not name the "
                                     f"{len(sc.chunks)} chunks of the data section")
    if sc.statistics is not None and sc.statistics.chunk_count != len(sc.chunks):
        raise CorruptLog(summary_at, f"the statistics count {sc.statistics.chunk_count} chunks, the data section "
                                     f"holds {len(sc.chunks)}")
