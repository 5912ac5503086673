"""The simulated kitchens and mobile manipulator (PyBullet, DIRECT mode).

``SimRobot`` implements ``robot_iface.robot.Robot``; it is all that skills may use.
``SimWorld`` (``robot.world``) is the evaluation interface: ground truth, forcing an
opening, and a prior map with realistic error. Kitchen specs are TOML files shipped in
``robot_iface/sim/kitchens/``; ``load_kitchen`` reads them into frozen dataclasses.
"""

from robot_iface.sim import _quiet_import  # noqa: F401  (first: pybullet without its banner)
from robot_iface.sim._faults import Fault, FaultInjector, GraspLoss, JointFault
from robot_iface.sim._from_map import (
    MapDefaults,
    MapKitchen,
    SkippedObject,
    build_kitchen_from_map,
    kitchen_from_map,
    kitchen_to_toml,
)
from robot_iface.sim._robot import (
    SimConfig,
    SimRobot,
    StrengthProfile,
)
from robot_iface.sim._show import show_kitchen, top_view_camera
from robot_iface.sim._spec import (
    ArticulatedSpec,
    BoxSpec,
    HandleSpec,
    KitchenSpec,
    PhysicsSpec,
    kitchen_names,
    load_kitchen,
    parse_kitchen,
    validate_kitchen,
)
from robot_iface.sim._world import GroundTruth, PriorObject, SimWorld

__all__ = [
    "ArticulatedSpec",
    "BoxSpec",
    "Fault",
    "FaultInjector",
    "GraspLoss",
    "GroundTruth",
    "HandleSpec",
    "JointFault",
    "KitchenSpec",
    "MapDefaults",
    "MapKitchen",
    "PhysicsSpec",
    "PriorObject",
    "SimConfig",
    "SimRobot",
    "SimWorld",
    "SkippedObject",
    "StrengthProfile",
    "build_kitchen_from_map",
    "kitchen_from_map",
    "kitchen_names",
    "kitchen_to_toml",
    "load_kitchen",
    "parse_kitchen",
    "show_kitchen",
    "top_view_camera",
    "validate_kitchen",
]
