"""The visual-servoing model: rigs of 1-4 cameras, projections, interaction matrices (paper section 2).

Importable without robosuite; everything broadcasts over leading batch dimensions.
"""

from .interaction import (
    camera_interaction,
    interaction_3d,
    kernel_basis_eq6,
    naive_interaction,
    point_interaction,
    projection_jacobian,
    rig_interaction,
    rig_point_jacobian,
    screw_transform,
    stacked_mono_interaction,
    stereo_interaction,
    stereo_point_jacobian,
)
from .jacobi import complement_rows, complement_rows_soa, rows_of, svd_rows, svd_rows_soa
from .linalg import RTOL, kernel, null_projector, numerical_rank, pinv, principal_angles, singular_values
from .projection import large_projection_operator, projection_switch
from .rig import MAX_CAMERAS, PinholeCamera, Rig, StereoRig, perturb_camera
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
from .stacking import Stacking, expected_naive_rank, expected_proper_rank, stacked_interactions, stacking_at
from .stereo import depth_from_disparity, disparity, triangulate

__all__ = [
    "MAX_CAMERAS", "PinholeCamera", "RTOL", "Rig", "Stacking", "StereoRig", "camera_interaction", "complement_rows",
    "complement_rows_soa", "depth_from_disparity", "disparity", "expected_naive_rank", "expected_proper_rank",
    "interaction_3d", "invert", "kernel", "kernel_basis_eq6", "large_projection_operator", "make_transform",
    "matrix_to_quat",
    "naive_interaction", "null_projector", "numerical_rank", "perturb_camera", "pinv", "point_interaction",
    "principal_angles", "projection_jacobian", "projection_switch", "quat_to_matrix", "rig_interaction",
    "rig_point_jacobian", "rows_of",
    "screw_transform", "se3_exp", "se3_log", "singular_values", "skew", "so3_exp", "so3_log",
    "stacked_interactions", "stacked_mono_interaction", "stacking_at", "stereo_interaction",
    "stereo_point_jacobian", "svd_rows", "svd_rows_soa", "transform_points", "translation", "triangulate",
]
