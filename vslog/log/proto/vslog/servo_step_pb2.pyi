from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Phase(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PHASE_UNSPECIFIED: _ClassVar[Phase]
    POSITIONING: _ClassVar[Phase]
    SECONDARY: _ClassVar[Phase]
PHASE_UNSPECIFIED: Phase
POSITIONING: Phase
SECONDARY: Phase

class Matrix(_message.Message):
    __slots__ = ("rows", "cols", "data")
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    rows: int
    cols: int
    data: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, rows: _Optional[int] = ..., cols: _Optional[int] = ..., data: _Optional[_Iterable[float]] = ...) -> None: ...

class BlobStats(_message.Message):
    __slots__ = ("valid", "u", "v", "area", "aspect_ratio", "orientation", "reason")
    VALID_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    AREA_FIELD_NUMBER: _ClassVar[int]
    ASPECT_RATIO_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    valid: bool
    u: float
    v: float
    area: float
    aspect_ratio: float
    orientation: float
    reason: str
    def __init__(self, valid: _Optional[bool] = ..., u: _Optional[float] = ..., v: _Optional[float] = ..., area: _Optional[float] = ..., aspect_ratio: _Optional[float] = ..., orientation: _Optional[float] = ..., reason: _Optional[str] = ...) -> None: ...

class ServoStep(_message.Message):
    __slots__ = ("iteration", "sim_time", "phase", "law", "valid", "s", "s_star", "e1", "z_hat", "z_true", "blob_left", "blob_right", "v_cmd", "v_meas", "v_sec", "L", "W", "W_singular_values", "W_rank", "W_kernel", "v_ker", "v_range", "q", "qdot", "p_e_true", "blobs_left", "blobs_right", "blobs", "n_cameras", "v_jla")
    ITERATION_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    LAW_FIELD_NUMBER: _ClassVar[int]
    VALID_FIELD_NUMBER: _ClassVar[int]
    S_FIELD_NUMBER: _ClassVar[int]
    S_STAR_FIELD_NUMBER: _ClassVar[int]
    E1_FIELD_NUMBER: _ClassVar[int]
    Z_HAT_FIELD_NUMBER: _ClassVar[int]
    Z_TRUE_FIELD_NUMBER: _ClassVar[int]
    BLOB_LEFT_FIELD_NUMBER: _ClassVar[int]
    BLOB_RIGHT_FIELD_NUMBER: _ClassVar[int]
    V_CMD_FIELD_NUMBER: _ClassVar[int]
    V_MEAS_FIELD_NUMBER: _ClassVar[int]
    V_SEC_FIELD_NUMBER: _ClassVar[int]
    L_FIELD_NUMBER: _ClassVar[int]
    W_FIELD_NUMBER: _ClassVar[int]
    W_SINGULAR_VALUES_FIELD_NUMBER: _ClassVar[int]
    W_RANK_FIELD_NUMBER: _ClassVar[int]
    W_KERNEL_FIELD_NUMBER: _ClassVar[int]
    V_KER_FIELD_NUMBER: _ClassVar[int]
    V_RANGE_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    P_E_TRUE_FIELD_NUMBER: _ClassVar[int]
    BLOBS_LEFT_FIELD_NUMBER: _ClassVar[int]
    BLOBS_RIGHT_FIELD_NUMBER: _ClassVar[int]
    BLOBS_FIELD_NUMBER: _ClassVar[int]
    N_CAMERAS_FIELD_NUMBER: _ClassVar[int]
    V_JLA_FIELD_NUMBER: _ClassVar[int]
    iteration: int
    sim_time: float
    phase: Phase
    law: str
    valid: bool
    s: _containers.RepeatedScalarFieldContainer[float]
    s_star: _containers.RepeatedScalarFieldContainer[float]
    e1: _containers.RepeatedScalarFieldContainer[float]
    z_hat: float
    z_true: float
    blob_left: BlobStats
    blob_right: BlobStats
    v_cmd: _containers.RepeatedScalarFieldContainer[float]
    v_meas: _containers.RepeatedScalarFieldContainer[float]
    v_sec: _containers.RepeatedScalarFieldContainer[float]
    L: Matrix
    W: Matrix
    W_singular_values: _containers.RepeatedScalarFieldContainer[float]
    W_rank: int
    W_kernel: Matrix
    v_ker: _containers.RepeatedScalarFieldContainer[float]
    v_range: _containers.RepeatedScalarFieldContainer[float]
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    p_e_true: _containers.RepeatedScalarFieldContainer[float]
    blobs_left: _containers.RepeatedCompositeFieldContainer[BlobStats]
    blobs_right: _containers.RepeatedCompositeFieldContainer[BlobStats]
    blobs: _containers.RepeatedCompositeFieldContainer[BlobStats]
    n_cameras: int
    v_jla: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, iteration: _Optional[int] = ..., sim_time: _Optional[float] = ..., phase: _Optional[_Union[Phase, str]] = ..., law: _Optional[str] = ..., valid: _Optional[bool] = ..., s: _Optional[_Iterable[float]] = ..., s_star: _Optional[_Iterable[float]] = ..., e1: _Optional[_Iterable[float]] = ..., z_hat: _Optional[float] = ..., z_true: _Optional[float] = ..., blob_left: _Optional[_Union[BlobStats, _Mapping]] = ..., blob_right: _Optional[_Union[BlobStats, _Mapping]] = ..., v_cmd: _Optional[_Iterable[float]] = ..., v_meas: _Optional[_Iterable[float]] = ..., v_sec: _Optional[_Iterable[float]] = ..., L: _Optional[_Union[Matrix, _Mapping]] = ..., W: _Optional[_Union[Matrix, _Mapping]] = ..., W_singular_values: _Optional[_Iterable[float]] = ..., W_rank: _Optional[int] = ..., W_kernel: _Optional[_Union[Matrix, _Mapping]] = ..., v_ker: _Optional[_Iterable[float]] = ..., v_range: _Optional[_Iterable[float]] = ..., q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ..., p_e_true: _Optional[_Iterable[float]] = ..., blobs_left: _Optional[_Iterable[_Union[BlobStats, _Mapping]]] = ..., blobs_right: _Optional[_Iterable[_Union[BlobStats, _Mapping]]] = ..., blobs: _Optional[_Iterable[_Union[BlobStats, _Mapping]]] = ..., n_cameras: _Optional[int] = ..., v_jla: _Optional[_Iterable[float]] = ...) -> None: ...

class MatrixColumns(_message.Message):
    __slots__ = ("rows", "cols", "data")
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    rows: _containers.RepeatedScalarFieldContainer[int]
    cols: _containers.RepeatedScalarFieldContainer[int]
    data: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, rows: _Optional[_Iterable[int]] = ..., cols: _Optional[_Iterable[int]] = ..., data: _Optional[_Iterable[float]] = ...) -> None: ...

class BlobStatsColumns(_message.Message):
    __slots__ = ("valid", "u", "v", "area", "aspect_ratio", "orientation", "reason")
    VALID_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    AREA_FIELD_NUMBER: _ClassVar[int]
    ASPECT_RATIO_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    valid: _containers.RepeatedScalarFieldContainer[bool]
    u: _containers.RepeatedScalarFieldContainer[float]
    v: _containers.RepeatedScalarFieldContainer[float]
    area: _containers.RepeatedScalarFieldContainer[float]
    aspect_ratio: _containers.RepeatedScalarFieldContainer[float]
    orientation: _containers.RepeatedScalarFieldContainer[float]
    reason: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, valid: _Optional[_Iterable[bool]] = ..., u: _Optional[_Iterable[float]] = ..., v: _Optional[_Iterable[float]] = ..., area: _Optional[_Iterable[float]] = ..., aspect_ratio: _Optional[_Iterable[float]] = ..., orientation: _Optional[_Iterable[float]] = ..., reason: _Optional[_Iterable[str]] = ...) -> None: ...

class ServoStepColumns(_message.Message):
    __slots__ = ("iteration", "sim_time", "phase", "law", "valid", "s", "s_star", "e1", "z_hat", "z_true", "blob_left", "blob_right", "v_cmd", "v_meas", "v_sec", "L", "W", "W_singular_values", "W_rank", "W_kernel", "v_ker", "v_range", "q", "qdot", "p_e_true", "blobs_left", "blobs_right", "blobs", "n_cameras", "v_jla")
    ITERATION_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    LAW_FIELD_NUMBER: _ClassVar[int]
    VALID_FIELD_NUMBER: _ClassVar[int]
    S_FIELD_NUMBER: _ClassVar[int]
    S_STAR_FIELD_NUMBER: _ClassVar[int]
    E1_FIELD_NUMBER: _ClassVar[int]
    Z_HAT_FIELD_NUMBER: _ClassVar[int]
    Z_TRUE_FIELD_NUMBER: _ClassVar[int]
    BLOB_LEFT_FIELD_NUMBER: _ClassVar[int]
    BLOB_RIGHT_FIELD_NUMBER: _ClassVar[int]
    V_CMD_FIELD_NUMBER: _ClassVar[int]
    V_MEAS_FIELD_NUMBER: _ClassVar[int]
    V_SEC_FIELD_NUMBER: _ClassVar[int]
    L_FIELD_NUMBER: _ClassVar[int]
    W_FIELD_NUMBER: _ClassVar[int]
    W_SINGULAR_VALUES_FIELD_NUMBER: _ClassVar[int]
    W_RANK_FIELD_NUMBER: _ClassVar[int]
    W_KERNEL_FIELD_NUMBER: _ClassVar[int]
    V_KER_FIELD_NUMBER: _ClassVar[int]
    V_RANGE_FIELD_NUMBER: _ClassVar[int]
    Q_FIELD_NUMBER: _ClassVar[int]
    QDOT_FIELD_NUMBER: _ClassVar[int]
    P_E_TRUE_FIELD_NUMBER: _ClassVar[int]
    BLOBS_LEFT_FIELD_NUMBER: _ClassVar[int]
    BLOBS_RIGHT_FIELD_NUMBER: _ClassVar[int]
    BLOBS_FIELD_NUMBER: _ClassVar[int]
    N_CAMERAS_FIELD_NUMBER: _ClassVar[int]
    V_JLA_FIELD_NUMBER: _ClassVar[int]
    iteration: _containers.RepeatedScalarFieldContainer[int]
    sim_time: _containers.RepeatedScalarFieldContainer[float]
    phase: _containers.RepeatedScalarFieldContainer[int]
    law: _containers.RepeatedScalarFieldContainer[str]
    valid: _containers.RepeatedScalarFieldContainer[bool]
    s: _containers.RepeatedScalarFieldContainer[float]
    s_star: _containers.RepeatedScalarFieldContainer[float]
    e1: _containers.RepeatedScalarFieldContainer[float]
    z_hat: _containers.RepeatedScalarFieldContainer[float]
    z_true: _containers.RepeatedScalarFieldContainer[float]
    blob_left: BlobStatsColumns
    blob_right: BlobStatsColumns
    v_cmd: _containers.RepeatedScalarFieldContainer[float]
    v_meas: _containers.RepeatedScalarFieldContainer[float]
    v_sec: _containers.RepeatedScalarFieldContainer[float]
    L: MatrixColumns
    W: MatrixColumns
    W_singular_values: _containers.RepeatedScalarFieldContainer[float]
    W_rank: _containers.RepeatedScalarFieldContainer[int]
    W_kernel: MatrixColumns
    v_ker: _containers.RepeatedScalarFieldContainer[float]
    v_range: _containers.RepeatedScalarFieldContainer[float]
    q: _containers.RepeatedScalarFieldContainer[float]
    qdot: _containers.RepeatedScalarFieldContainer[float]
    p_e_true: _containers.RepeatedScalarFieldContainer[float]
    blobs_left: BlobStatsColumns
    blobs_right: BlobStatsColumns
    blobs: BlobStatsColumns
    n_cameras: _containers.RepeatedScalarFieldContainer[int]
    v_jla: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, iteration: _Optional[_Iterable[int]] = ..., sim_time: _Optional[_Iterable[float]] = ..., phase: _Optional[_Iterable[int]] = ..., law: _Optional[_Iterable[str]] = ..., valid: _Optional[_Iterable[bool]] = ..., s: _Optional[_Iterable[float]] = ..., s_star: _Optional[_Iterable[float]] = ..., e1: _Optional[_Iterable[float]] = ..., z_hat: _Optional[_Iterable[float]] = ..., z_true: _Optional[_Iterable[float]] = ..., blob_left: _Optional[_Union[BlobStatsColumns, _Mapping]] = ..., blob_right: _Optional[_Union[BlobStatsColumns, _Mapping]] = ..., v_cmd: _Optional[_Iterable[float]] = ..., v_meas: _Optional[_Iterable[float]] = ..., v_sec: _Optional[_Iterable[float]] = ..., L: _Optional[_Union[MatrixColumns, _Mapping]] = ..., W: _Optional[_Union[MatrixColumns, _Mapping]] = ..., W_singular_values: _Optional[_Iterable[float]] = ..., W_rank: _Optional[_Iterable[int]] = ..., W_kernel: _Optional[_Union[MatrixColumns, _Mapping]] = ..., v_ker: _Optional[_Iterable[float]] = ..., v_range: _Optional[_Iterable[float]] = ..., q: _Optional[_Iterable[float]] = ..., qdot: _Optional[_Iterable[float]] = ..., p_e_true: _Optional[_Iterable[float]] = ..., blobs_left: _Optional[_Union[BlobStatsColumns, _Mapping]] = ..., blobs_right: _Optional[_Union[BlobStatsColumns, _Mapping]] = ..., blobs: _Optional[_Union[BlobStatsColumns, _Mapping]] = ..., n_cameras: _Optional[_Iterable[int]] = ..., v_jla: _Optional[_Iterable[float]] = ...) -> None: ...
