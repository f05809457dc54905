"""``inspect_log``: what a log holds and whether it is intact (the data behind ``vslog info``).

Unlike :func:`vslog.log.read_run`, this decompresses every chunk, images too, and checks its
CRC; the verdict (``completeness``) is the reader's: "complete", "truncated", "stopped_early"
(with ``stopped_reason``); a corrupt file raises :class:`LogError` naming the byte offset.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

from . import _chunk_reader
from ._scanner import CorruptLog
from .errors import LogError
from .reader import decode_metadata, load_chunk, open_mcap, read_run, scan
from .schemas import STEP_TOPIC


def inspect_log(path: str | os.PathLike) -> dict:
    """A JSON-able description of a log: topics (schema, encoding, message count), steps,
    duration, metadata records, integrity. Raises :class:`LogError` for bad files (not for a
    truncated one: ``completeness`` is then "truncated" and the counts are what can be read)."""
    path = Path(path)
    run = read_run(path)  # the verdict, and the checks of steps and metadata
    f, size = open_mcap(path)
    with f:
        sc = scan(path, f, size, check_data_crc=True)
        counts: Counter[int] = Counter()
        first: dict[int, int] = {}
        last: dict[int, int] = {}
        compression: Counter[str] = Counter()
        try:
            for ref in sc.chunks:
                raw = load_chunk(path, f, ref)
                compression[ref.compression or "none"] += 1
                for cid, t, _off, _data in _chunk_reader.iter_chunk_messages(raw, sc, ref.offset):
                    counts[cid] += 1
                    first[cid] = min(first.get(cid, t), t)
                    last[cid] = max(last.get(cid, t), t)
            sc.check_data_crc()
        except CorruptLog as exc:
            raise LogError(f"{path}: {exc}") from None
    topics = []
    for cid, ch in sorted(sc.channels.items()):
        schema = sc.schemas.get(ch.schema_id)
        topics.append({"topic": ch.topic, "schema": schema.name if schema else "", "encoding": ch.message_encoding,
                       "messages": counts.get(cid, 0)})
    step_ids = [cid for cid, ch in sc.channels.items() if ch.topic == STEP_TOPIC]
    steps = sum(counts.get(c, 0) for c in step_ids)
    if steps == 0:
        raise LogError(f"{path}: no {STEP_TOPIC} messages"
                       + (" (the file is truncated before the first complete chunk)" if sc.truncated else ""))
    t0 = min(first.values()) if first else 0
    t1 = max(last.values()) if last else 0
    st0 = min(first[c] for c in step_ids if c in first)
    st1 = max(last[c] for c in step_ids if c in last)
    stats = sc.statistics
    if not sc.truncated and stats is not None and stats.message_count != sum(counts.values()):
        raise LogError(f"{path}: corrupt: the summary counts {stats.message_count} messages, the data section "
                       f"holds {sum(counts.values())}")
    return {
        "path": str(path),
        "size_bytes": size,
        "library": sc.header.library if sc.header else "",
        "profile": sc.header.profile if sc.header else "",
        "truncated": sc.truncated,
        "completeness": run.completeness,
        "stopped_reason": run.stopped_reason,
        "steps": steps,
        "start_time_s": st0 / 1e9,
        "end_time_s": st1 / 1e9,
        "duration_s": (st1 - st0) / 1e9,
        "messages": sum(counts.values()),
        "message_time_range_s": [t0 / 1e9, t1 / 1e9],
        "topics": topics,
        "metadata": decode_metadata(path, sc),
        "integrity": {
            "summary": sc.has_summary and not sc.truncated,
            "footer": sc.footer is not None and not sc.truncated,
            "chunks": len(sc.chunks),
            "chunk_compression": dict(compression),
            "chunk_crcs": "ok",
            "data_crc": _crc_word(sc.data_crc_ok, sc.data_crc_checked, sc.truncated),
            "summary_crc": "ok" if sc.summary_crc_ok else ("not written" if sc.has_summary else "absent"),
            "truncated_at_byte": sc.truncated_at,
        },
    }


def _crc_word(ok: bool | None, checked: bool, truncated: bool) -> str:
    if checked:
        return "ok" if ok else "error"
    return "absent (truncated)" if truncated else "not written"
