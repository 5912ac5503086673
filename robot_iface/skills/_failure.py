"""The closed list of failure modes, and the safe state every failure ends in."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["FailureMode", "SkillOutcome"]


class FailureMode(StrEnum):
    """Why an attempt failed. The values name the ontology's ``am:FailureMode`` individuals
    in snake case; ``iri_name`` gives the local name of the IRI."""

    HANDLE_NOT_FOUND = "handle_not_found"
    GRASP_FAILED = "grasp_failed"
    SLIPPED_AT_START = "slipped_at_start"
    SLIPPED_DURING_MOTION = "slipped_during_motion"
    TOO_HEAVY_AT_START = "too_heavy_at_start"
    TOO_HEAVY_DURING_MOTION = "too_heavy_during_motion"
    LOCKED = "locked"
    BLOCKED = "blocked"
    WORKSPACE_LIMIT = "workspace_limit"
    IK_FAILURE = "ik_failure"
    TIMEOUT = "timeout"
    NOT_PUSHABLE = "not_pushable"
    CONTACT_LOST = "contact_lost"
    ROBOT_FAULT = "robot_fault"

    @property
    def iri_name(self) -> str:
        """Local name of the ontology individual, e.g. ``"TooHeavyAtStart"``."""
        if self is FailureMode.IK_FAILURE:
            return "IKFailure"
        return "".join(part.capitalize() for part in self.value.split("_"))


class SkillOutcome(StrEnum):
    """Outcome of one skill or task phase."""

    SUCCEEDED = "succeeded"
    FAILED = "failed"
    SKIPPED = "skipped"
