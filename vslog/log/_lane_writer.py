"""``LaneWriter``: chunked, compressed MCAP writing on top of the ``mcap`` package's record classes.

Why not ``mcap.writer.Writer``: it has one open chunk for all channels. Here messages go to
*lanes*, one open chunk each (a :class:`ChunkBuilder`), so the small ``/servo/step`` messages
never share a chunk with camera frames: loading a run's steps then decompresses only the state
chunks (the chunk indexes say which channels a chunk holds), and a crash loses at most one open
chunk per lane. Schemas and channels are written as top-level records before any chunk, so
every chunk can be read on its own. The file is a standard MCAP: any MCAP reader opens it.
"""

from __future__ import annotations

import time
import zlib
from collections import defaultdict
from typing import BinaryIO

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from ._records import (
    CHUNK_HEAD,
    FOOTER_BODY,
    FOOTER_CRC_PART,
    MAGIC,
    MESSAGE_HEAD_SIZE,
    MESSAGE_RECORD,
    RECORD_HEAD,
    U32,
    U64,
    chunk_body_size,
    message_index_record,
)


class ChunkBuilder:
    """One open chunk: its records, time range and per-channel message index."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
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
        self.buf += MESSAGE_RECORD.pack(Opcode.MESSAGE, MESSAGE_HEAD_SIZE + len(data), channel_id, sequence,
                                        log_time, log_time)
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
        self._lanes: dict[str, ChunkBuilder] = {}
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._t0: int | None = None
        self._t1 = 0
        self.chunks_s = 0.0  # time spent closing chunks (compressing, indexing, writing, flushing to the OS)

    # -- raw output -----------------------------------------------------------------------
    def _emit(self, data: bytes | bytearray | memoryview) -> int:
        offset = self._pos
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)
        return offset

    def _emit_record(self, record: McapRecord) -> tuple[int, int]:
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
            chunk = self._lanes[lane] = ChunkBuilder()
        chunk.add(channel_id, log_time, data, sequence)
        self._counts[channel_id] += 1
        self._t0 = log_time if self._t0 is None else min(self._t0, log_time)
        self._t1 = max(self._t1, log_time)
        if len(chunk.buf) >= self._chunk_size:
            t0 = time.perf_counter()
            self._close_chunk(chunk)
            self.chunks_s += time.perf_counter() - t0

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self._emit_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def flush(self) -> None:
        t0 = time.perf_counter()
        for chunk in self._lanes.values():
            self._close_chunk(chunk)
        self._out.flush()
        self.chunks_s += time.perf_counter() - t0

    def finish(self) -> None:
        """Close the chunks, write DataEnd, the summary (schemas, channels, statistics, chunk
        and metadata indexes, summary offsets), the footer with its CRC and the closing magic."""
        for chunk in self._lanes.values():
            self._close_chunk(chunk)
        self._emit_record(DataEnd(data_section_crc=self._crc))
        summary_start = self._pos
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list) -> None:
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
        crc = zlib.crc32(FOOTER_CRC_PART.pack(Opcode.FOOTER, FOOTER_BODY.size, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self._emit(summary)
        self._emit_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                 summary_crc=crc))
        self._emit(MAGIC)
        self._out.flush()

    # -- chunks ---------------------------------------------------------------------------
    def _close_chunk(self, chunk: ChunkBuilder) -> None:
        if chunk.n == 0:
            return
        raw = bytes(chunk.buf)
        data = self._zstd.compress(raw) if self._compression == "zstd" else raw
        comp = self._compression.encode()
        head = (RECORD_HEAD.pack(Opcode.CHUNK, chunk_body_size(self._compression, len(data)))
                + CHUNK_HEAD.pack(chunk.start, chunk.end, len(raw), zlib.crc32(raw))
                + U32.pack(len(comp)) + comp + U64.pack(len(data)))
        chunk_offset = self._emit(head)
        self._emit(data)
        chunk_length = self._pos - chunk_offset
        index_offsets: dict[int, int] = {}
        index_bytes = bytearray()
        for channel_id, records in chunk.index.items():
            index_offsets[channel_id] = self._pos + len(index_bytes)
            index_bytes += message_index_record(channel_id, records)
        self._emit(index_bytes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.start, message_end_time=chunk.end, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=index_offsets,
            message_index_length=len(index_bytes), compression=self._compression,
            compressed_size=len(data), uncompressed_size=len(raw)))
        chunk.reset()
