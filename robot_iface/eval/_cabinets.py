"""The ``cabinets`` protocol (Rühr et al. 2012)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robot_iface.eval._protocol import EvalProtocol, ProtocolUnavailableError
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = ["CabinetsProtocol"]


class CabinetsProtocol(EvalProtocol):
    """104 trials over the five seed kitchens' 29 objects."""

    name = "cabinets"
    title = "Opening cabinets, drawers and appliances"

    def check_available(self) -> None:
        raise ProtocolUnavailableError("the cabinets protocol is not written yet")

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        return []

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        return {}

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        return {}
