"""The committed protobuf code is what protoc generates from the committed .proto."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

PROTO_ROOT = Path(__file__).resolve().parents[1] / "vslog" / "log" / "proto"
PROTO = "vslog/servo_step.proto"


def test_generated_code_matches_proto(tmp_path: Path) -> None:
    pytest.importorskip("grpc_tools", reason="grpcio-tools (dev dependency) provides protoc")
    subprocess.run([sys.executable, "-m", "grpc_tools.protoc", f"-I{PROTO_ROOT}", f"--python_out={tmp_path}",
                    f"--pyi_out={tmp_path}", str(PROTO_ROOT / PROTO)], check=True)
    for name in ("servo_step_pb2.py", "servo_step_pb2.pyi"):
        fresh = (tmp_path / "vslog" / name).read_text()
        committed = (PROTO_ROOT / "vslog" / name).read_text()
        assert fresh == committed, (f"vslog/log/proto/vslog/{name} is out of date: regenerate with "
                                    f"`cd vslog/log/proto && python -m grpc_tools.protoc -I. --python_out=. "
                                    f"--pyi_out=. {PROTO}`")


def test_generated_code_loads_with_installed_runtime() -> None:
    from vslog.log.proto.vslog import servo_step_pb2 as pb

    assert pb.ServoStep.DESCRIPTOR.full_name == "vslog.ServoStep"
    assert dict(pb.Phase.items()) == {"PHASE_UNSPECIFIED": 0, "POSITIONING": 1, "SECONDARY": 2}


def test_phase_enum_matches_step_phase() -> None:
    from vslog.log.proto.vslog import servo_step_pb2 as pb
    from vslog.step import Phase

    for p in Phase:
        assert pb.Phase.Value(p.name) == p.value


def test_columns_view_is_wire_compatible() -> None:
    """Every ServoStep field has a ServoStepColumns field of the same number and name."""
    from vslog.log.proto.vslog import servo_step_pb2 as pb

    steps = pb.ServoStep.DESCRIPTOR.fields_by_number
    cols = pb.ServoStepColumns.DESCRIPTOR.fields_by_number
    assert set(steps) == set(cols)
    for number, f in steps.items():
        assert cols[number].name == f.name
        if f.message_type is None:
            assert cols[number].is_repeated
