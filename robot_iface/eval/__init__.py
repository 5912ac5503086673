"""Evaluation: the seed experiments replayed in simulation, reported next to the papers.

``run_protocol(name, out_dir, trials=..., workers=..., seed=..., resume=...)`` runs a
protocol's trials as independent jobs (one process each), records one JSON line per trial
in ``out_dir/trials.jsonl`` and writes ``summary.json``, ``report.md`` and PNG plots
computed from those records alone (``write_outputs`` recomputes them). Protocols:
``handles``, ``cabinets``, ``teach-repeat``, ``doors`` (see ``protocol_names``). Evaluation
is the only code that reads the simulator's ground truth.
"""

from robot_iface.eval._fronts import front_from_prior, refine_front
from robot_iface.eval._protocol import (
    EvalProtocol,
    ProtocolUnavailableError,
    Target,
    get_protocol,
    protocol_names,
    rate_row,
    register_protocol,
)
from robot_iface.eval._records import TrialRecord, TrialSpec, read_records
from robot_iface.eval._runner import Progress, RunResult, run_protocol, spread_order, write_outputs

__all__ = [
    "EvalProtocol",
    "Progress",
    "ProtocolUnavailableError",
    "RunResult",
    "Target",
    "TrialRecord",
    "TrialSpec",
    "front_from_prior",
    "get_protocol",
    "protocol_names",
    "rate_row",
    "read_records",
    "refine_front",
    "register_protocol",
    "run_protocol",
    "spread_order",
    "write_outputs",
]
