"""The writer's packed records are the bytes the ``mcap`` package's record classes write."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
from mcap.data_stream import RecordBuilder
from mcap.records import MessageIndex

from vslog.log._records import message_index_record

u64 = st.integers(0, 2**64 - 1)


@given(st.integers(0, 2**16 - 1), st.lists(st.tuples(u64, u64), max_size=40))
def test_message_index_record_is_mcaps(channel_id: int, records: list[tuple[int, int]]) -> None:
    rb = RecordBuilder()
    MessageIndex(channel_id=channel_id, records=records).write(rb)
    assert message_index_record(channel_id, records) == rb.end()
