"""Model: frames and attitude kinematics, the physical plant (6)-(7), the PH form (10)-(16)."""

from aphi.model.frames import (
    COS_THETA_MIN,
    SingularAttitudeError,
    check_attitude,
    euler_rate_matrix,
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    rotation_zyx,
)
from aphi.model.plant import NX, apply_wrench_at_point, plant_derivative

__all__ = [
    "COS_THETA_MIN",
    "NX",
    "SingularAttitudeError",
    "apply_wrench_at_point",
    "check_attitude",
    "euler_rate_matrix",
    "euler_rate_matrix_dot",
    "euler_rate_matrix_inv",
    "plant_derivative",
    "rotation_zyx",
]
