"""The ``doors`` protocol (Jain & Kemp): room doors with lever handles, one locked.

It needs simulated room doors (a door leaf in a wall, a lever handle, a latch, push or pull
side, locked or not) and the behaviours that twist, push and traverse them. Until the
simulator has them the protocol refuses to run with a clear error instead of producing
numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robot_iface.eval._protocol import EvalProtocol, ProtocolUnavailableError, Target
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = ["DoorsProtocol", "room_doors_available"]


def room_doors_available() -> bool:
    """True if the simulator's kitchen specs know a room-door kind."""
    from robot_iface.sim._spec import OBJECT_KINDS

    return any("room" in kind for kind in OBJECT_KINDS)


class DoorsProtocol(EvalProtocol):
    """Six room doors, five trials each, one locked (Jain & Kemp 2009)."""

    name = "doors"
    title = "Room doors: locate, twist, push, traverse"
    description = (
        "Six room doors with lever handles, five trials each, one of them locked (Jain & Kemp): "
        "locate the handle, decide whether the door is locked, twist the lever, decide "
        "whether it can be pushed, push it open and drive through."
    )
    targets = (
        Target("locked door detected", ("locked_detected", "rate"), ">=", 1.0, "6/6"),
        Target("unlocked doors traversed", ("traversed", "rate"), ">=", 23 / 24, "21/24"),
    )

    def check_available(self) -> None:
        if not room_doors_available():
            raise ProtocolUnavailableError(
                "room doors are not available in this build: the simulator has no room-door "
                "kind (lever handle, latch, doorway) and the skills have no twist/push/traverse "
                "behaviours, so the doors protocol cannot run"
            )
        raise ProtocolUnavailableError(
            "the doors protocol is not implemented yet: the simulator knows room doors, but "
            "this evaluation has no trials for them"
        )

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        self.check_available()
        return []

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        self.check_available()
        return {}

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        return {}
