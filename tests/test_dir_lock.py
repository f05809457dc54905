"""The directory lock shared by `vslog run` and `vslog sweep` (vslog.dir_lock)."""

from __future__ import annotations

import os

import pytest

from vslog.dir_lock import DirectoryInUse, holder_of, locked


def test_a_second_holder_is_refused_naming_the_first_and_the_lock_dies_with_its_holder(tmp_path):
    with locked(tmp_path, "vslog sweep") as lock_path:
        assert holder_of(lock_path) == f"pid {os.getpid()}, vslog sweep"
        with pytest.raises(DirectoryInUse) as exc, locked(tmp_path, "vslog run"):
            pass  # a second open file description: flock refuses it even in the same process
        assert exc.value.holder == f"pid {os.getpid()}, vslog sweep" and exc.value.directory == tmp_path
    with locked(tmp_path, "vslog run") as lock_path:  # released: free again
        assert holder_of(lock_path).endswith("vslog run")


def test_an_unreadable_holder_is_unknown(tmp_path):
    (tmp_path / "lock").write_bytes(b"\xff\xfe")
    assert holder_of(tmp_path / "lock") == "pid unknown"
    assert holder_of(tmp_path / "missing") == "pid unknown"
