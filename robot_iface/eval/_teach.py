"""The ``teach-repeat`` protocol (Nagahama et al.): teach a door once by clicks, repeat it.

Its pieces are door candidates, door features and recall (``mapping``) and operating an
object along a known model (the skills). The teaching step and the repetition trials are not
written yet, so the protocol refuses to run with a clear error instead of producing numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robot_iface.eval._protocol import EvalProtocol, ProtocolUnavailableError, Target
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = ["TeachRepeatProtocol"]


class TeachRepeatProtocol(EvalProtocol):
    """Six objects taught once, 24 repetitions from two positions (Nagahama et al.)."""

    name = "teach-repeat"
    title = "Teach once, repeat from a handle click"
    description = (
        "Six objects (two drawers, two left- and two right-hinged doors) taught once by "
        "clicks, then repeated 24 times from two positions with open and close (Nagahama et al.)."
    )
    targets = (
        Target("teaching", ("teaching", "rate"), ">=", 1.0, "100 %"),
        Target("repetition", ("repetition", "rate"), ">=", 0.95, "71 %"),
        Target("visual recall", ("recall", "rate"), ">=", 1.0, "100 %"),
    )

    def check_available(self) -> None:
        raise ProtocolUnavailableError(
            "the teach-repeat protocol is not implemented in this build's evaluation: door "
            "candidates, recall and operating an object along a known model exist, but the "
            "teaching step (a model computed from a clicked door candidate and the chosen "
            "hinge) and the repetition trials are not written yet"
        )

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        self.check_available()
        return []

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        self.check_available()
        return {}

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        return {}
