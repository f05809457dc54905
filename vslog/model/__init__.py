"""The stereo visual-servoing model: rig, projections, interaction matrices (paper section 2).

Importable without robosuite; everything broadcasts over leading batch dimensions.
"""

from .interaction import (
    camera_interaction,
    interaction_3d,
    kernel_basis_eq6,
    point_interaction,
    projection_jacobian,
    screw_transform,
    stacked_mono_interaction,
    stereo_interaction,
    stereo_point_jacobian,
)
from .jacobi import complement_rows, complement_rows_soa, rows_of, svd_rows, svd_rows_soa
from .linalg import RTOL, kernel, null_projector, numerical_rank, pinv, principal_angles, singular_values
from .projection import large_projection_operator, projection_switch
from .rig import PinholeCamera, StereoRig
from .se3 import (
    invert,
    make_transform,
    matrix_to_quat,
    quat_to_matrix,
    se3_exp,
    se3_log,
    skew,
    so3_exp,
    so3_log,
    transform_points,
    translation,
)
from .stereo import depth_from_disparity, disparity, triangulate

__all__ = [
    "RTOL", "camera_interaction", "complement_rows", "complement_rows_soa", "depth_from_disparity", "disparity",
    "interaction_3d", "invert", "kernel", "kernel_basis_eq6", "large_projection_operator", "make_transform",
    "matrix_to_quat", "null_projector", "numerical_rank", "PinholeCamera", "pinv", "point_interaction",
    "principal_angles", "projection_jacobian", "projection_switch", "quat_to_matrix", "rows_of", "screw_transform",
    "se3_exp", "se3_log", "singular_values", "skew", "so3_exp", "so3_log", "stacked_mono_interaction",
    "stereo_interaction", "stereo_point_jacobian", "StereoRig", "svd_rows", "svd_rows_soa", "transform_points",
    "translation", "triangulate",
]
