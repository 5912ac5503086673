"""The simulated kitchens and mobile manipulator (PyBullet, DIRECT mode).

``SimRobot`` implements ``robot_iface.robot.Robot``; it is all that skills may use.
``SimWorld`` (``robot.world``) is the evaluation interface: ground truth, forcing an
opening, and a prior map with realistic error. Kitchen specs are TOML files shipped in
``robot_iface/sim/kitchens/``; ``load_kitchen`` reads them into frozen dataclasses.
"""

from robot_iface.sim._camera import KINECT_QVGA, KINECT_VGA
from robot_iface.sim._robot import (
    DEFAULT_STRENGTH,
    STRENGTH_PROFILES,
    STRONG_STRENGTH,
    SimConfig,
    SimRobot,
    StrengthProfile,
)
from robot_iface.sim._show import show_kitchen, top_view_camera
from robot_iface.sim._spec import (
    HANDLE_KINDS,
    OBJECT_KINDS,
    ArticulatedSpec,
    BoxSpec,
    HandleSpec,
    KitchenSpec,
    PhysicsSpec,
    kitchen_names,
    load_kitchen,
    parse_kitchen,
)
from robot_iface.sim._world import GroundTruth, PriorObject, SimWorld

__all__ = [
    "DEFAULT_STRENGTH",
    "HANDLE_KINDS",
    "KINECT_QVGA",
    "KINECT_VGA",
    "OBJECT_KINDS",
    "STRENGTH_PROFILES",
    "STRONG_STRENGTH",
    "ArticulatedSpec",
    "BoxSpec",
    "GroundTruth",
    "HandleSpec",
    "KitchenSpec",
    "PhysicsSpec",
    "PriorObject",
    "SimConfig",
    "SimRobot",
    "SimWorld",
    "StrengthProfile",
    "kitchen_names",
    "load_kitchen",
    "parse_kitchen",
    "show_kitchen",
    "top_view_camera",
]
