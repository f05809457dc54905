"""Reading a chunk: its payload decompressed and CRC-checked, and the messages in it.

Inside a chunk the records are ``opcode | length | body`` as at the top level (MCAP allows
schemas, channels and messages there); offsets are into the uncompressed records.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from typing import BinaryIO

import zstandard
from mcap.opcode import Opcode
from mcap.records import Channel, Schema

from ._records import (
    CHUNK_CRC_AT,
    MESSAGE_HEAD,
    MESSAGE_HEAD_SIZE,
    MESSAGE_ID_TIME,
    MESSAGE_PAYLOAD_AT,
    RECORD_HEAD,
    RECORD_HEAD_SIZE,
    U32,
    MalformedRecord,
    parse_record,
)
from ._scanner import ChunkRef, CorruptLog, Scan

#: a chunk that claims more than this uncompressed, with no size in its zstd frame, is damaged
_MAX_UNCOMPRESSED = 1 << 31
_dctx = zstandard.ZstdDecompressor()


def load_chunk(f: BinaryIO, ref: ChunkRef, *, validate_crc: bool = True) -> bytes:
    """The chunk's uncompressed records (CRC-checked when the chunk has a CRC); damage raises
    :class:`CorruptLog` at the chunk's offset."""
    # one read from the CRC field to the end of the payload
    crc_at = ref.offset + CHUNK_CRC_AT
    f.seek(crc_at)
    block = f.read(ref.data_offset + ref.data_length - crc_at)
    if len(block) != ref.data_offset + ref.data_length - crc_at:
        raise CorruptLog(ref.offset, "the chunk runs past the end of the file")
    ref.uncompressed_crc = U32.unpack_from(block)[0]
    data = memoryview(block)[ref.data_offset - crc_at:]
    try:
        raw = _decompress(ref, data)
    except (zstandard.ZstdError, RuntimeError, ValueError) as exc:
        raise CorruptLog(ref.offset, f"the chunk does not decompress ({exc})") from None
    if len(raw) != ref.uncompressed_size:
        raise CorruptLog(ref.offset, f"the chunk holds {len(raw)} bytes, its header says {ref.uncompressed_size}")
    if validate_crc and ref.uncompressed_crc:
        actual = zlib.crc32(raw)
        if actual != ref.uncompressed_crc:
            raise CorruptLog(ref.offset, f"chunk CRC {actual:#010x} != {ref.uncompressed_crc:#010x}")
    return raw


def _decompress(ref: ChunkRef, data: memoryview) -> bytes:
    if ref.compression == "zstd":
        content = zstandard.frame_content_size(data)
        if content >= 0 and content != ref.uncompressed_size:
            raise ValueError(f"the zstd frame holds {content} bytes, the chunk header says {ref.uncompressed_size}")
        if content < 0 and ref.uncompressed_size > _MAX_UNCOMPRESSED:
            raise ValueError(f"an uncompressed size of {ref.uncompressed_size} bytes")
        return _dctx.decompress(data, max_output_size=ref.uncompressed_size)
    if ref.compression == "":
        return bytes(data)
    if ref.compression == "lz4":
        import lz4.frame  # only for files written by other tools

        return lz4.frame.decompress(bytes(data))
    raise ValueError(f"unsupported chunk compression {ref.compression!r}")


def collect_messages(raw: bytes, scan: Scan, wanted: dict[int, tuple[list, list]], at: int = 0) -> None:
    """Append (log_time, payload) of the messages of the ``wanted`` channels in an uncompressed
    chunk (at byte ``at`` of the file) to their lists (the hot loop of loading a run: kept flat
    on purpose)."""
    pos = 0
    n = len(raw)
    unpack_head = RECORD_HEAD.unpack_from
    unpack_msg = MESSAGE_ID_TIME.unpack_from
    head_size, payload_at = RECORD_HEAD_SIZE, MESSAGE_PAYLOAD_AT
    message, schema, channel = Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL
    while pos + head_size <= n:
        opcode, length = unpack_head(raw, pos)
        end = pos + head_size + length
        if end > n:
            break
        if opcode == message:
            if length < MESSAGE_HEAD_SIZE:
                break
            channel_id, log_time = unpack_msg(raw, pos + head_size)
            lists = wanted.get(channel_id)
            if lists is not None:
                lists[0].append(log_time)
                lists[1].append(raw[pos + payload_at: end])
        elif opcode == schema or opcode == channel:
            _add_definition(raw, pos, length, opcode, scan, at)
        pos = end
    if pos != n:
        raise CorruptLog(at, f"the records in the chunk do not add up to its size (at {pos} of {n})")


def _add_definition(raw: bytes, pos: int, length: int, opcode: int, scan: Scan, at: int) -> None:
    try:
        r = parse_record(opcode, raw[pos + RECORD_HEAD_SIZE: pos + RECORD_HEAD_SIZE + length])
    except MalformedRecord as exc:
        raise CorruptLog(at, f"{exc} in the chunk") from None
    if isinstance(r, Schema):
        scan.schemas.setdefault(r.id, r)
    elif isinstance(r, Channel):
        scan.channels.setdefault(r.id, r)


def iter_chunk_messages(raw: bytes, scan: Scan, at: int = 0) -> Iterator[tuple[int, int, int, bytes]]:
    """(channel_id, log_time, offset, data) of the messages in an uncompressed chunk (at byte
    ``at`` of the file); schema and channel records found inside chunks (other writers put them
    there) go into ``scan``."""
    pos = 0
    n = len(raw)
    while pos + RECORD_HEAD_SIZE <= n:
        opcode, length = RECORD_HEAD.unpack_from(raw, pos)
        body_end = pos + RECORD_HEAD_SIZE + length
        if body_end > n or (opcode == Opcode.MESSAGE and length < MESSAGE_HEAD_SIZE):
            break
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, _pub = MESSAGE_HEAD.unpack_from(raw, pos + RECORD_HEAD_SIZE)
            yield channel_id, log_time, pos, raw[pos + MESSAGE_PAYLOAD_AT: body_end]
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            _add_definition(raw, pos, length, opcode, scan, at)
        pos = body_end
    if pos != n:
        raise CorruptLog(at, f"the records in the chunk do not add up to its size (at {pos} of {n})")


def message_at(raw: bytes, offset: int, at: int = 0) -> bytes:
    """The payload of the message record at ``offset`` in an uncompressed chunk (at byte ``at``
    of the file): a message index that points elsewhere is damage."""
    if 0 <= offset <= len(raw) - MESSAGE_PAYLOAD_AT:
        opcode, length = RECORD_HEAD.unpack_from(raw, offset)
        end = offset + RECORD_HEAD_SIZE + length
        if opcode == Opcode.MESSAGE and length >= MESSAGE_HEAD_SIZE and end <= len(raw):
            return raw[offset + MESSAGE_PAYLOAD_AT: end]
    raise CorruptLog(at, f"the message index points at byte {offset} of the chunk, where no message is")
