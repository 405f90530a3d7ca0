"""The prismatic inverted pendulum with a flywheel (paper Section II) and its manifolds."""

from psp_opt.model.contact import Mode, Stance
from psp_opt.model.frames import (
    heading_frame,
    heading_frame_3d,
    heading_frames,
    rotation_2d,
    rotation_z,
)
from psp_opt.model.manifold import (
    lateral_sigma,
    orbital_energy,
    sigma_apex,
    sigma_general,
)
from psp_opt.model.pendulum import (
    CoMSurface,
    PendulumState1D,
    moment_balance_residual,
    pendulum_acceleration,
    point_foot_yaw_torque,
    propagate_1d,
    time_to_crossing,
    time_to_position,
)

__all__ = [
    "CoMSurface",
    "Mode",
    "PendulumState1D",
    "Stance",
    "heading_frame",
    "heading_frame_3d",
    "heading_frames",
    "lateral_sigma",
    "moment_balance_residual",
    "orbital_energy",
    "pendulum_acceleration",
    "point_foot_yaw_torque",
    "propagate_1d",
    "rotation_2d",
    "rotation_z",
    "sigma_apex",
    "sigma_general",
    "time_to_crossing",
    "time_to_position",
]
