"""The MCAP record layout the log's writer and scanner share: sizes derived from the format's
field widths, and one parser for every top-level record.

A record is ``opcode (u8) | length (u64) | body``; the sizes below are the bodies' fixed parts
(MCAP format 0x30, https://mcap.dev/spec).
"""

from __future__ import annotations

import io
import itertools
import struct
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))  # "\x89MCAP0\r\n", at both ends of a file

RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
RECORD_HEAD_SIZE = RECORD_HEAD.size  # 9

#: Message body: channel id u16, sequence u32, log time u64, publish time u64, then the payload
MESSAGE_HEAD = struct.Struct("<HIQQ")
MESSAGE_HEAD_SIZE = MESSAGE_HEAD.size  # 22
MESSAGE_PAYLOAD_AT = RECORD_HEAD_SIZE + MESSAGE_HEAD_SIZE  # 31: from the start of a message record
MESSAGE_RECORD = struct.Struct("<BQHIQQ")  # a message record's head and fixed body fields
MESSAGE_ID_TIME = struct.Struct("<H4xQ")  # channel id and log time only (the reader's hot loop)

#: Chunk body: start, end, uncompressed size (u64 each), uncompressed CRC (u32), then the
#: compression name (u32 length + bytes) and the records (u64 length + bytes)
CHUNK_HEAD = struct.Struct("<QQQI")
CHUNK_CRC_AT = RECORD_HEAD_SIZE + 8 * 3  # the CRC field, from the start of a chunk record
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")


def chunk_body_size(compression: str, data_length: int) -> int:
    """The body length of a chunk record with this compression name and payload size."""
    return CHUNK_HEAD.size + U32.size + len(compression.encode()) + U64.size + data_length


#: MessageIndex body: channel id u16, then (log time u64, offset u64) pairs behind a u32 byte length
MESSAGE_INDEX_HEAD = struct.Struct("<HI")
MESSAGE_INDEX_ENTRY = struct.Struct("<QQ")
MESSAGE_INDEX_ENTRY_SIZE = MESSAGE_INDEX_ENTRY.size  # 16


def message_index_record(channel_id: int, records: list[tuple[int, int]]) -> bytes:
    """The MessageIndex record of one channel of a chunk: its (log time, offset) pairs, packed
    at once (the bytes of ``mcap.records.MessageIndex.write``, a tenth of its Python calls)."""
    n = MESSAGE_INDEX_ENTRY_SIZE * len(records)
    return (RECORD_HEAD.pack(Opcode.MESSAGE_INDEX, MESSAGE_INDEX_HEAD.size + n) + MESSAGE_INDEX_HEAD.pack(channel_id, n)
            + struct.pack(f"<{2 * len(records)}Q", *itertools.chain.from_iterable(records)))


#: ChunkIndex body, its first fields: message start time, end time, chunk start offset (u64 each)
CHUNK_INDEX_HEAD = struct.Struct("<QQQ")

#: Footer body: summary start u64, summary offset start u64, summary CRC u32
FOOTER_BODY = struct.Struct("<QQI")
FOOTER_RECORD_SIZE = RECORD_HEAD_SIZE + FOOTER_BODY.size  # 29
FILE_TAIL_SIZE = FOOTER_RECORD_SIZE + len(MAGIC)  # 37: a complete file ends with these bytes
#: the footer's fields that its summary CRC covers after the summary: opcode, length, two offsets
FOOTER_CRC_PART = struct.Struct("<BQQQ")

DATA_END_BODY_SIZE = 4  # the data-section CRC, u32
DATA_END_RECORD_SIZE = RECORD_HEAD_SIZE + DATA_END_BODY_SIZE  # 13

#: the opcodes MCAP defines (others are reserved)
KNOWN_OPCODES = frozenset(int(o) for o in Opcode)
#: records that belong to the summary section only (one in the data section is damage)
SUMMARY_ONLY = frozenset({Opcode.CHUNK_INDEX, Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.STATISTICS,
                          Opcode.SUMMARY_OFFSET})
#: records the summary section may hold
SUMMARY_RECORDS = SUMMARY_ONLY | {Opcode.SCHEMA, Opcode.CHANNEL}

_READERS: dict[int, Any] = {
    Opcode.HEADER: Header, Opcode.FOOTER: Footer, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
    Opcode.MESSAGE_INDEX: MessageIndex, Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.STATISTICS: Statistics, Opcode.METADATA: Metadata,
    Opcode.METADATA_INDEX: MetadataIndex, Opcode.SUMMARY_OFFSET: SummaryOffset, Opcode.DATA_END: DataEnd,
}


class MalformedRecord(Exception):
    """A record whose body does not parse as its opcode says (damage)."""


def opcode_name(opcode: int) -> str:
    return Opcode(opcode).name if opcode in KNOWN_OPCODES else f"unknown opcode {opcode:#04x}"


def parse_record(opcode: int, body: bytes | memoryview) -> McapRecord | None:
    """The record of a top-level (non-chunk, non-message) body; None for messages and chunks,
    which the scanner reads field by field. Raises :class:`MalformedRecord`."""
    cls = _READERS.get(opcode)
    if cls is None:
        return None
    if opcode == Opcode.FOOTER and len(body) != FOOTER_BODY.size:
        raise MalformedRecord(f"a footer of {len(body)} bytes, not {FOOTER_BODY.size}")
    if opcode == Opcode.DATA_END and len(body) != DATA_END_BODY_SIZE:
        raise MalformedRecord(f"a DataEnd record of {len(body)} bytes, not {DATA_END_BODY_SIZE}")
    try:
        return cls.read(ReadDataStream(io.BytesIO(body)))
    except (McapError, UnicodeDecodeError, ValueError, struct.error, OverflowError) as exc:
        raise MalformedRecord(f"a malformed {opcode_name(opcode)} record ({exc or type(exc).__name__})") from None
