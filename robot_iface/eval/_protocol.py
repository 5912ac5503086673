"""The protocol interface, the registry, and helpers for tables and report text."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from articulation.errors import ArtimapError, InvalidInputError
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = [
    "EvalProtocol",
    "ProtocolUnavailableError",
    "Target",
    "get_protocol",
    "markdown_table",
    "protocol_names",
    "rate_row",
    "register_protocol",
    "stats_row",
]


class ProtocolUnavailableError(ArtimapError, RuntimeError):
    """A protocol needs something this build does not have (e.g. room doors)."""


def rate_row(trials: int, successes: int) -> dict[str, Any]:
    """``{"trials", "successes", "rate"}``; the rate is None when there were no trials."""
    return {
        "trials": int(trials),
        "successes": int(successes),
        "rate": (successes / trials) if trials else None,
    }


def stats_row(values: Iterable[float | None], *, scale: float = 1.0) -> dict[str, Any]:
    """Mean, standard deviation, median and max of the finite values (times ``scale``)."""
    v = np.array([float(x) for x in values if x is not None and math.isfinite(float(x))])
    if len(v) == 0:
        return {"n": 0, "mean": None, "std": None, "median": None, "max": None}
    v = v * scale
    return {
        "n": len(v),
        "mean": float(np.mean(v)),
        "std": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0,
        "median": float(np.median(v)),
        "max": float(np.max(np.abs(v))),
    }


@dataclass(frozen=True, slots=True)
class Target:
    """A target of the issue and the paper's number, for one value of the summary.

    Attributes
    ----------
    label : what is measured, in words.
    path : keys into the summary leading to the value (e.g. ``("overall", "rate")``).
    op : ``">="`` or ``"<="``; ``"abs<="`` compares the absolute value.
    goal : the target value (rates as fractions).
    paper : the paper's value, in words (e.g. ``"51.9 %"``).
    unit : ``"%"`` shows fractions as percentages; anything else is printed after the value.
    """

    label: str
    path: tuple[str, ...]
    op: str
    goal: float
    paper: str
    unit: str = "%"

    def value(self, summary: Mapping[str, Any]) -> float | None:
        """The measured value, or None if the summary does not hold it."""
        node: Any = summary
        for key in self.path:
            if not isinstance(node, Mapping) or key not in node:
                return None
            node = node[key]
        return None if node is None else float(node)

    def met(self, summary: Mapping[str, Any]) -> bool | None:
        """True / False, or None when there is no value to compare."""
        v = self.value(summary)
        if v is None:
            return None
        if self.op == ">=":
            return v >= self.goal - 1e-12
        if self.op == "<=":
            return v <= self.goal + 1e-12
        if self.op == "abs<=":
            return abs(v) <= self.goal + 1e-12
        raise InvalidInputError(f"unknown target operator {self.op!r}")

    def fmt(self, v: float | None) -> str:
        """A value in the target's unit."""
        if v is None:
            return "n/a"
        if self.unit == "%":
            return f"{100 * v:.1f} %"
        return f"{v:.3g} {self.unit}".strip()

    def goal_text(self) -> str:
        """The target as text, e.g. ``>= 90.0 %``."""
        op = "|x| <=" if self.op == "abs<=" else self.op
        return f"{op} {self.fmt(self.goal)}"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)


def pct(v: float | None) -> str:
    """A fraction as a percentage, or n/a."""
    return "n/a" if v is None else f"{100 * v:.1f} %"


def num(v: float | None, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, or n/a."""
    return "n/a" if v is None else f"{v:.{digits}g}"


class EvalProtocol:
    """An evaluation protocol: its trials, how to run one, and how to tabulate records.

    Subclasses set ``name``, ``title``, ``targets`` and implement :meth:`trial_specs`,
    :meth:`run_trial` and :meth:`tables`; :meth:`report` and :meth:`plots` have defaults.
    :meth:`run_trial` runs in its own process: it must not rely on state of the parent.
    Tables are computed from the trial records only, never from state kept while running.
    """

    name: str = ""
    title: str = ""
    #: Short description of the paper and the setting, for the report.
    description: str = ""
    targets: tuple[Target, ...] = ()
    #: A trial that runs longer than this is killed and recorded as crashed, seconds.
    trial_timeout_s: float = 900.0
    #: Modules imported in the parent before the workers fork, so that every trial of a run
    #: runs the same code even if the files change while the run goes on.
    preload: tuple[str, ...] = ()

    def check_available(self) -> None:
        """Raise :class:`ProtocolUnavailableError` if this build cannot run the protocol."""

    def prepare(self) -> None:
        """Work done once in the parent before trials start (e.g. filling a cache)."""

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        """The protocol's full, ordered list of trials for a run seed."""
        raise NotImplementedError

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        """Run one trial (in a worker process) and return its measurements (JSON values)."""
        raise NotImplementedError

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        """The summary's tables, one key per table, from the records alone."""
        raise NotImplementedError

    def report(self, summary: Mapping[str, Any], records: Sequence[TrialRecord]) -> str:
        """Markdown body of the report (the tables next to the paper's numbers)."""
        return ""

    def failure_explanation(
        self, target: Target, summary: Mapping[str, Any], records: Sequence[TrialRecord]
    ) -> str:
        """Why a target was missed, in plain words from the failure modes."""
        return ""

    def plots(
        self, summary: Mapping[str, Any], records: Sequence[TrialRecord], out_dir: Path
    ) -> list[Path]:
        """Write PNG plots into ``out_dir``; return their paths."""
        return []


_REGISTRY: dict[str, Callable[[], EvalProtocol]] = {}


def register_protocol(name: str, factory: Callable[[], EvalProtocol]) -> None:
    """Make a protocol available to ``artimap eval --protocol NAME`` (and to the runner)."""
    _REGISTRY[name] = factory


def _load_builtin() -> None:
    if _REGISTRY:
        return
    from robot_iface.eval._cabinets import CabinetsProtocol
    from robot_iface.eval._doors import RoomDoorsProtocol
    from robot_iface.eval._handles import HandlesProtocol
    from robot_iface.eval._teach import TeachRepeatProtocol

    for cls in (CabinetsProtocol, RoomDoorsProtocol, HandlesProtocol, TeachRepeatProtocol):
        _REGISTRY.setdefault(cls.name, cls)


def protocol_names() -> tuple[str, ...]:
    """The registered protocols, sorted."""
    _load_builtin()
    return tuple(sorted(_REGISTRY))


def get_protocol(name: str) -> EvalProtocol:
    """A new instance of the protocol ``name``.

    Raises
    ------
    InvalidInputError
        If no protocol has that name.
    """
    _load_builtin()
    if name not in _REGISTRY:
        raise InvalidInputError(
            f"unknown protocol {name!r} (must be one of: {', '.join(sorted(_REGISTRY))})"
        )
    return _REGISTRY[name]()


def trial_seed(run_seed: int, index: int) -> int:
    """A trial's seed from the run seed and its index (independent streams, reproducible)."""
    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])
