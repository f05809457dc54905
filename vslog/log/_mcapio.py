"""Low-level MCAP writing and scanning on top of the ``mcap`` package's record classes.

Why not ``mcap.writer.Writer``: it has one open chunk for all channels. Here messages go to
*lanes*, one open chunk each, so the small ``/servo/step`` messages never share a chunk with
camera frames: loading a run's steps then decompresses only the state chunks (the chunk
indexes say which channels a chunk holds), and a crash loses at most one open chunk per lane.
Schemas and channels are written as top-level records before any chunk, so every chunk can be
read on its own. The file is a standard MCAP: any MCAP reader opens it.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_REC_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc


class _Lane:
    """One open chunk: its record bytes, time range and per-channel message index."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.start = 0
        self.end = 0
        self.n = 0
        self.index: dict[int, list[tuple[int, int]]] = defaultdict(list)

    def add(self, channel_id: int, log_time: int, data: bytes, sequence: int) -> None:
        if self.n == 0 or log_time < self.start:
            self.start = log_time
        if log_time > self.end or self.n == 0:
            self.end = log_time
        self.index[channel_id].append((log_time, len(self.buf)))
        self.buf += _MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence, log_time, log_time)
        self.buf += data
        self.n += 1


class LaneWriter:
    """Chunked, compressed MCAP writer with independent chunk lanes (not thread-safe: one
    thread writes). ``flush()`` closes the open chunks and pushes the bytes to the OS, so a
    process killed after it leaves everything up to that point readable."""

    def __init__(self, stream: BinaryIO, *, chunk_size: int = 1 << 20, compression: str = "zstd",
                 zstd_level: int = 3) -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression must be 'zstd' or '', got {compression!r}")
        self._out = stream
        self._pos = 0
        self._crc = 0  # data-section CRC: every byte from the magic to the DataEnd record
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._lanes: dict[str, _Lane] = {}
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._t0: int | None = None
        self._t1 = 0
        self._finished = False

    # -- raw output -----------------------------------------------------------------------
    def _emit(self, data: bytes | bytearray | memoryview) -> int:
        offset = self._pos
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)
        return offset

    def _emit_record(self, record) -> tuple[int, int]:
        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        return self._emit(data), len(data)

    # -- public API -----------------------------------------------------------------------
    def start(self, *, profile: str = "", library: str = "vslog") -> None:
        self._emit(MAGIC)
        self._emit_record(Header(profile=profile, library=library))

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._emit_record(schema)
        return schema.id

    def add_channel(self, topic: str, schema_id: int, message_encoding: str = "protobuf",
                    metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._emit_record(channel)
        return channel.id

    def add_message(self, lane: str, channel_id: int, log_time: int, data: bytes, sequence: int = 0) -> None:
        chunk = self._lanes.get(lane)
        if chunk is None:
            chunk = self._lanes[lane] = _Lane()
        chunk.add(channel_id, log_time, data, sequence)
        self._counts[channel_id] += 1
        self._t0 = log_time if self._t0 is None else min(self._t0, log_time)
        self._t1 = max(self._t1, log_time)
        if len(chunk.buf) >= self._chunk_size:
            self._close_chunk(chunk)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self._emit_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def flush(self) -> None:
        for chunk in self._lanes.values():
            self._close_chunk(chunk)
        self._out.flush()

    def finish(self) -> None:
        """Close the chunks, write DataEnd, the summary (schemas, channels, statistics, chunk
        and metadata indexes, summary offsets), the footer with its CRC and the closing magic."""
        for chunk in self._lanes.values():
            self._close_chunk(chunk)
        self._emit_record(DataEnd(data_section_crc=self._crc))
        summary_start = self._pos
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records) -> None:
            start = rb.count
            for r in records:
                r.write(rb)
            if rb.count > start:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                             group_length=rb.count - start))

        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._t0 or 0, message_end_time=self._t1,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        self._emit(summary)
        self._emit_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                 summary_crc=crc))
        self._emit(MAGIC)
        self._out.flush()
        self._finished = True

    # -- chunks ---------------------------------------------------------------------------
    def _close_chunk(self, chunk: _Lane) -> None:
        if chunk.n == 0:
            return
        raw = bytes(chunk.buf)
        data = self._zstd.compress(raw) if self._compression == "zstd" else raw
        comp = self._compression.encode()
        head = (_REC_HEAD.pack(Opcode.CHUNK, 8 * 3 + 4 + 4 + len(comp) + 8 + len(data))
                + _CHUNK_HEAD.pack(chunk.start, chunk.end, len(raw), zlib.crc32(raw))
                + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(data)))
        chunk_offset = self._emit(head)
        self._emit(data)
        chunk_length = self._pos - chunk_offset
        index_offsets: dict[int, int] = {}
        rb = RecordBuilder()
        for channel_id, records in chunk.index.items():
            index_offsets[channel_id] = self._pos + rb.count
            MessageIndex(channel_id=channel_id, records=records).write(rb)
        index_bytes = rb.end()
        self._emit(index_bytes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start, message_end_time=chunk.end, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=index_offsets,
            message_index_length=len(index_bytes), compression=self._compression,
            compressed_size=len(data), uncompressed_size=len(raw)))
        chunk.__init__()


# ---------------------------------------------------------------------------------------
# Scanning


class TruncatedRecord(Exception):
    """A record runs past the end of the file: the file was cut there (a crashed writer)."""


@dataclass
class ChunkRef:
    """Where a chunk is and what it holds (``channels`` None when its message indexes are
    missing, e.g. the last chunk of a crashed run)."""

    offset: int  # of the chunk record
    start: int
    end: int
    uncompressed_size: int
    uncompressed_crc: int  # -1: not read yet
    compression: str
    data_offset: int
    data_length: int
    channels: set[int] | None = None
    message_index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> MessageIndex record


@dataclass
class Scan:
    """The file's top-level structure."""

    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    statistics: Statistics | None = None
    footer: Footer | None = None
    has_summary: bool = False
    truncated: bool = False  # no footer: the writer did not finish
    truncated_at: int | None = None
    summary_crc_ok: bool | None = None  # None: no CRC written
    data_crc_ok: bool | None = None  # None: not checked or not written
    data_crc_checked: bool = False


def _read_exact(f: BinaryIO, n: int) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise TruncatedRecord()
    return data


def read_footer(f: BinaryIO, size: int) -> Footer | None:
    """The footer if the file ends with a well-formed footer and the closing magic."""
    tail = 9 + 20 + 8
    if size < 8 + tail:
        return None
    f.seek(size - tail)
    data = f.read(tail)
    if data[-8:] != MAGIC or data[0] != Opcode.FOOTER or struct.unpack_from("<Q", data, 1)[0] != 20:
        return None
    start, offset_start, crc = struct.unpack_from("<QQI", data, 9)
    if start > size or offset_start > size:
        return None
    return Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc)


def _summary_crc_ok(summary: bytes, footer: Footer) -> bool | None:
    if footer.summary_crc == 0:
        return None
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, footer.summary_start, footer.summary_offset_start),
                     zlib.crc32(summary))
    return crc == footer.summary_crc


def scan_summary(f: BinaryIO, size: int, footer: Footer) -> Scan | None:
    """The structure from the summary section (no pass over the data); None if there is no
    usable summary (no chunk indexes)."""
    if footer.summary_start == 0:
        return None
    f.seek(footer.summary_start)
    summary = _read_exact(f, size - 9 - 20 - 8 - footer.summary_start)
    scan = Scan(size=size, footer=footer, has_summary=True)
    scan.summary_crc_ok = _summary_crc_ok(summary, footer)
    pos = 0
    chunk_indexes: list[ChunkIndex] = []
    metadata_indexes: list[MetadataIndex] = []
    while pos + 9 <= len(summary):
        opcode, length = _REC_HEAD.unpack_from(summary, pos)
        body = summary[pos + 9: pos + 9 + length]
        if len(body) != length:
            return None
        s = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.SCHEMA:
            r = Schema.read(s)
            scan.schemas[r.id] = r
        elif opcode == Opcode.CHANNEL:
            r = Channel.read(s)
            scan.channels[r.id] = r
        elif opcode == Opcode.STATISTICS:
            scan.statistics = Statistics.read(s)
        elif opcode == Opcode.CHUNK_INDEX:
            chunk_indexes.append(ChunkIndex.read(s))
        elif opcode == Opcode.METADATA_INDEX:
            metadata_indexes.append(MetadataIndex.read(s))
        pos += 9 + length
    if not chunk_indexes:
        return None
    for ci in chunk_indexes:
        comp = ci.compression.encode()
        data_offset = ci.chunk_start_offset + 9 + 8 * 3 + 4 + 4 + len(comp) + 8
        scan.chunks.append(ChunkRef(
            offset=ci.chunk_start_offset, start=ci.message_start_time, end=ci.message_end_time,
            uncompressed_size=ci.uncompressed_size, uncompressed_crc=-1, compression=ci.compression,
            data_offset=data_offset, data_length=ci.compressed_size,
            channels=set(ci.message_index_offsets), index_offsets=dict(ci.message_index_offsets)))
    for mi in metadata_indexes:
        f.seek(mi.offset)
        rec = _read_exact(f, mi.length)
        scan.metadata.append(Metadata.read(ReadDataStream(io.BytesIO(rec[9:]))))
    return scan


def read_message_index(f: BinaryIO, ref: ChunkRef, channel_id: int) -> list[tuple[int, int]]:
    """(log_time, offset in the uncompressed chunk) of one channel's messages in one chunk."""
    if channel_id in ref.message_index:
        return ref.message_index[channel_id]
    if channel_id not in ref.index_offsets:
        return []
    f.seek(ref.index_offsets[channel_id])
    opcode, length = _REC_HEAD.unpack(_read_exact(f, 9))
    mi = MessageIndex.read(ReadDataStream(io.BytesIO(_read_exact(f, length))))
    ref.message_index[channel_id] = mi.records
    return mi.records


def scan_linear(f: BinaryIO, size: int, *, check_data_crc: bool = False) -> Scan:
    """Walk the top-level records from the start, skipping chunk payloads; stops cleanly where
    a crashed writer's file ends."""
    scan = Scan(size=size)
    f.seek(0)
    crc = 0
    if f.read(8) != MAGIC:
        raise ValueError("not an MCAP file (bad magic)")
    if check_data_crc:
        crc = zlib.crc32(MAGIC)
    pos = 8
    last_chunk: ChunkRef | None = None
    try:
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise TruncatedRecord()
            opcode, length = _REC_HEAD.unpack(head)
            if pos + 9 + length > size:
                raise TruncatedRecord()
            if opcode == Opcode.CHUNK:
                fixed = _read_exact(f, 8 * 3 + 4 + 4)
                start, end, usize, ucrc = _CHUNK_HEAD.unpack_from(fixed)
                clen = struct.unpack_from("<I", fixed, 28)[0]
                comp = _read_exact(f, clen).decode()
                dlen = struct.unpack("<Q", _read_exact(f, 8))[0]
                data_offset = pos + 9 + 32 + clen + 8
                ref = ChunkRef(offset=pos, start=start, end=end, uncompressed_size=usize,
                               uncompressed_crc=ucrc, compression=comp, data_offset=data_offset,
                               data_length=dlen, channels=set())
                if check_data_crc:
                    f.seek(pos)
                    remaining = 9 + length
                    while remaining:
                        block = f.read(min(remaining, 1 << 22))
                        crc = zlib.crc32(block, crc)
                        remaining -= len(block)
                ref.channels = None  # unknown until its message indexes are seen
                scan.chunks.append(ref)
                last_chunk = ref
                f.seek(pos + 9 + length)
            else:
                body = _read_exact(f, length)
                if check_data_crc and opcode != Opcode.DATA_END:
                    crc = zlib.crc32(body, zlib.crc32(head, crc))
                s = ReadDataStream(io.BytesIO(body))
                if opcode == Opcode.HEADER:
                    scan.header = Header.read(s)
                elif opcode == Opcode.SCHEMA:
                    r = Schema.read(s)
                    scan.schemas[r.id] = r
                elif opcode == Opcode.CHANNEL:
                    r = Channel.read(s)
                    scan.channels[r.id] = r
                elif opcode == Opcode.METADATA:
                    scan.metadata.append(Metadata.read(s))
                elif opcode == Opcode.MESSAGE_INDEX:
                    # message indexes follow their chunk; they say which channels it holds
                    if last_chunk is not None:
                        mi = MessageIndex.read(s)
                        if last_chunk.channels is None:
                            last_chunk.channels = set()
                        last_chunk.channels.add(mi.channel_id)
                        last_chunk.message_index[mi.channel_id] = mi.records
                elif opcode == Opcode.DATA_END:
                    expected = DataEnd.read(s).data_section_crc
                    if check_data_crc and expected != 0:
                        scan.data_crc_checked = True
                        scan.data_crc_ok = expected == crc
                elif opcode == Opcode.STATISTICS:
                    scan.statistics = Statistics.read(s)
                elif opcode == Opcode.FOOTER:
                    scan.footer = Footer.read(s)
                    scan.has_summary = scan.footer.summary_start != 0
                    break
                if opcode != Opcode.MESSAGE_INDEX:
                    last_chunk = None
            pos += 9 + length
    except TruncatedRecord:
        scan.truncated = True
        scan.truncated_at = pos
    if scan.footer is not None:
        footer = read_footer(f, size)
        if footer is None:  # the footer record is there but not the closing magic
            scan.truncated = True
        elif footer.summary_start:
            f.seek(footer.summary_start)
            scan.summary_crc_ok = _summary_crc_ok(_read_exact(f, size - 37 - footer.summary_start), footer)
    return scan


_dctx = zstandard.ZstdDecompressor()


class ChunkCRCError(Exception):
    def __init__(self, ref: ChunkRef, actual: int):
        super().__init__(f"chunk at byte {ref.offset}: CRC {actual:#010x} != {ref.uncompressed_crc:#010x}")
        self.ref = ref


def load_chunk(f: BinaryIO, ref: ChunkRef, *, validate_crc: bool = True) -> bytes:
    """The chunk's uncompressed records (CRC-checked when the chunk has one)."""
    # one read from the CRC field to the end of the payload (the chunk index lacks the CRC)
    crc_at = ref.offset + 9 + 24
    f.seek(crc_at)
    block = _read_exact(f, ref.data_offset + ref.data_length - crc_at)
    if ref.uncompressed_crc < 0:
        ref.uncompressed_crc = struct.unpack_from("<I", block)[0]
    data = memoryview(block)[ref.data_offset - crc_at:]
    if ref.compression == "zstd":
        raw = _dctx.decompress(data, max_output_size=ref.uncompressed_size)
    elif ref.compression == "":
        raw = bytes(data)
    elif ref.compression == "lz4":
        import lz4.frame  # only for files written by other tools

        raw = lz4.frame.decompress(bytes(data))
    else:
        raise ValueError(f"unsupported chunk compression {ref.compression!r}")
    if len(raw) != ref.uncompressed_size:
        raise ChunkCRCError(ref, zlib.crc32(raw))
    if validate_crc and ref.uncompressed_crc:
        actual = zlib.crc32(raw)
        if actual != ref.uncompressed_crc:
            raise ChunkCRCError(ref, actual)
    return raw


def collect_messages(raw: bytes, scan: Scan, wanted: dict[int, tuple[list, list]]) -> None:
    """Append (log_time, payload) of the messages of the ``wanted`` channels in an uncompressed
    chunk to their lists (the hot loop of loading a run: kept flat on purpose)."""
    pos = 0
    n = len(raw)
    unpack_head = _REC_HEAD.unpack_from
    unpack_msg = _MSG_ID_TIME.unpack_from
    message, schema, channel = Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL
    while pos + 9 <= n:
        opcode, length = unpack_head(raw, pos)
        if opcode == message:
            channel_id, log_time = unpack_msg(raw, pos + 9)
            lists = wanted.get(channel_id)
            if lists is not None:
                lists[0].append(log_time)
                lists[1].append(raw[pos + 31: pos + 9 + length])
        elif opcode == schema or opcode == channel:
            _add_definition(raw, pos, length, opcode, scan)
        pos += 9 + length


_MSG_ID_TIME = struct.Struct("<H4xQ")


def _add_definition(raw: bytes, pos: int, length: int, opcode: int, scan: Scan) -> None:
    s = ReadDataStream(io.BytesIO(raw[pos + 9: pos + 9 + length]))
    if opcode == Opcode.SCHEMA:
        r = Schema.read(s)
        scan.schemas.setdefault(r.id, r)
    else:
        r = Channel.read(s)
        scan.channels.setdefault(r.id, r)


def iter_chunk_messages(raw: bytes, scan: Scan):
    """(channel_id, log_time, offset, data) of the messages in an uncompressed chunk; schema
    and channel records found inside chunks (other writers put them there) go into ``scan``."""
    pos = 0
    n = len(raw)
    unpack_head = _REC_HEAD.unpack_from
    unpack_msg = struct.Struct("<HIQQ").unpack_from
    while pos + 9 <= n:
        opcode, length = unpack_head(raw, pos)
        body_end = pos + 9 + length
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, _pub = unpack_msg(raw, pos + 9)
            yield channel_id, log_time, pos, raw[pos + 31: body_end]
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            _add_definition(raw, pos, length, opcode, scan)
        pos = body_end


def message_at(raw: bytes, offset: int) -> bytes:
    """The payload of the message record at ``offset`` in an uncompressed chunk."""
    opcode, length = _REC_HEAD.unpack_from(raw, offset)
    if opcode != Opcode.MESSAGE:
        raise ValueError(f"no message record at offset {offset}")
    return raw[offset + 31: offset + 9 + length]


def file_size(f: BinaryIO) -> int:
    return os.fstat(f.fileno()).st_size
