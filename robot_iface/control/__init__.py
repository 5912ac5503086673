"""Controllers on the ``Robot`` protocol: Cartesian equilibrium point, joint-space PID."""

from robot_iface.control._impedance import EquilibriumPointController, ImpedanceConfig
from robot_iface.control._pid import (
    FollowResult,
    JointTrajectoryFollower,
    PidConfig,
    time_parameterize,
)

__all__ = [
    "EquilibriumPointController",
    "FollowResult",
    "ImpedanceConfig",
    "JointTrajectoryFollower",
    "PidConfig",
    "time_parameterize",
]
