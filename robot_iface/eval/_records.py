"""Trial specifications, trial records and the per-trial JSON lines file."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from articulation.errors import InvalidInputError

__all__ = [
    "TRIALS_FILE",
    "TrialRecord",
    "TrialSpec",
    "append_record",
    "jsonable",
    "read_records",
    "select_trials",
]

#: Name of the per-trial JSON lines file in a run's output folder.
TRIALS_FILE = "trials.jsonl"

#: Status of a trial that returned a result / that raised, died or timed out.
COMPLETED, CRASHED = "completed", "crashed"


@dataclass(frozen=True, slots=True, eq=False)
class TrialSpec:
    """One independent trial of a protocol.

    Attributes
    ----------
    trial_id : stable identifier, unique in the protocol (e.g. ``"kitchen1/drawer_top_left#2"``).
    index : position in the protocol's full list of trials.
    seed : the trial's own seed (drives the world's noise and the prior map's errors).
    params : what the trial does, JSON values only.
    """

    trial_id: str
    index: int
    seed: int
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, eq=False)
class TrialRecord:
    """What one trial produced: one line of ``trials.jsonl``.

    Attributes
    ----------
    status : ``"completed"`` (the trial returned ``result``) or ``"crashed"`` (it raised,
        its process died or it ran out of time; ``error`` says how).
    result : the protocol's measurements (JSON values), None if crashed.
    seconds : wall time of the trial.
    """

    trial_id: str
    index: int
    seed: int
    params: Mapping[str, Any]
    status: str
    result: Mapping[str, Any] | None
    error: str | None
    seconds: float

    @property
    def crashed(self) -> bool:
        """True if the trial did not return a result."""
        return self.status != COMPLETED

    def to_json(self) -> dict[str, Any]:
        """The record as a JSON object."""
        return {
            "trial": self.trial_id,
            "index": self.index,
            "seed": self.seed,
            "params": jsonable(self.params),
            "status": self.status,
            "result": jsonable(self.result),
            "error": self.error,
            "seconds": round(float(self.seconds), 3),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> TrialRecord:
        """Parse one JSON object written by :meth:`to_json`."""
        try:
            status = str(obj["status"])
            if status not in (COMPLETED, CRASHED):
                raise InvalidInputError(
                    f"trial status must be {COMPLETED!r} or {CRASHED!r} (got {status!r})"
                )
            result = obj.get("result")
            if status == COMPLETED and not isinstance(result, dict):
                raise InvalidInputError("a completed trial record needs a result object")
            return cls(
                trial_id=str(obj["trial"]),
                index=int(obj["index"]),
                seed=int(obj["seed"]),
                params=dict(obj.get("params") or {}),
                status=status,
                result=result if isinstance(result, dict) else None,
                error=None if obj.get("error") is None else str(obj["error"]),
                seconds=float(obj.get("seconds", 0.0)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, InvalidInputError):
                raise
            raise InvalidInputError(f"malformed trial record ({exc!r}): {dict(obj)}") from None


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays, tuples and non-finite floats made JSON-safe."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def append_record(path: Path, record: TrialRecord) -> None:
    """Append one record as a JSON line and flush it to disk (an interrupted run keeps it)."""
    line = json.dumps(record.to_json(), separators=(",", ":"), allow_nan=False)
    with path.open("a", encoding="utf-8") as fh:
        fh.write(line + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_records(path: Path, *, repair: bool = False) -> list[TrialRecord]:
    """Read ``trials.jsonl``; the newest record of each trial wins.

    A last line cut off by an interrupted run is ignored (and, with ``repair``, removed from
    the file so that appending continues cleanly). Any other malformed line is an error.

    Raises
    ------
    InvalidInputError
        If a line other than the last is not a valid trial record.
    """
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    by_id: dict[str, TrialRecord] = {}
    good: list[str] = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = TrialRecord.from_json(json.loads(line))
        except (json.JSONDecodeError, InvalidInputError) as exc:
            if n == len(lines) and not text.endswith("\n"):
                break  # cut off mid-write: that trial is simply not recorded
            raise InvalidInputError(f"{path}: line {n} is not a trial record: {exc}") from None
        by_id[rec.trial_id] = rec
        good.append(line)
    if repair and len(good) != len([ln for ln in lines if ln.strip()]):
        path.write_text("".join(ln + "\n" for ln in good), encoding="utf-8")
    return sorted(by_id.values(), key=lambda r: r.index)


def select_trials(specs: Sequence[TrialSpec], n: int | None) -> list[TrialSpec]:
    """The first ``n`` trials of an even spread over ``specs`` (all of them if ``n`` is None).

    An even spread (rather than the first ``n``) lets a small run touch every part of a
    protocol, e.g. every kitchen.

    Raises
    ------
    InvalidInputError
        If ``n`` < 1.
    """
    if n is None or n >= len(specs):
        return list(specs)
    if n < 1:
        raise InvalidInputError(f"--trials must be >= 1 (got {n})")
    picks = sorted({int(i * len(specs) / n) for i in range(n)})
    return [specs[i] for i in picks]


def unique_ids(specs: Iterable[TrialSpec]) -> None:
    """Raise if two specs share an id (a protocol bug)."""
    seen: set[str] = set()
    for s in specs:
        if s.trial_id in seen:
            raise InvalidInputError(f"duplicate trial id {s.trial_id!r}")
        seen.add(s.trial_id)
