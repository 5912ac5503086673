"""The markdown report of a run: targets next to the papers' numbers, the tables, plots."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robot_iface.eval._protocol import markdown_table
from robot_iface.eval._records import TrialRecord

if TYPE_CHECKING:
    from robot_iface.eval._protocol import EvalProtocol

__all__ = ["render_report"]


def render_report(
    protocol: EvalProtocol,
    summary: Mapping[str, Any],
    records: Sequence[TrialRecord],
    plots: Sequence[Path],
) -> str:
    """The whole ``report.md``: run facts, targets (met or missed and why), tables, plots."""
    run = summary.get("run", {})
    lines = [f"# {protocol.title or protocol.name}", ""]
    if protocol.description:
        lines += [protocol.description, ""]
    lines += [
        f"Protocol `{protocol.name}`, run seed {run.get('seed')}: {run.get('trials', 0)} trials "
        f"recorded ({run.get('completed', 0)} completed, {run.get('crashed', 0)} crashed), "
        f"{run.get('seconds', 0)} s of trial time in all. Reproduce with "
        f"`artimap eval --protocol {protocol.name} --out DIR --seed {run.get('seed')} "
        f"--trials {run.get('trials', 0)}`.",
        "",
        "Every number below is computed from the per-trial records in `trials.jsonl`.",
        "",
    ]
    for code in run.get("code", []):
        modified = code.get("modified_files") or []
        lines += [
            f"Code: commit `{str(code.get('commit'))[:12]}`"
            + (
                f", with uncommitted changes in {', '.join(f'`{m}`' for m in modified)}"
                if modified
                else ", no uncommitted changes"
            )
            + " (when the run or a resume started).",
            "",
        ]
    planned = int(run.get("planned", run.get("trials", 0)))
    if planned > int(run.get("trials", 0)):
        lines += [
            f"**Incomplete run: {run.get('trials', 0)} of {planned} planned trials are "
            "recorded** (trials run in an even spread over the protocol, so the recorded ones "
            "are a fair sample; `--resume` continues the run).",
            "",
        ]
    if protocol.targets:
        lines += ["## Targets", ""]
        rows = []
        missed = []
        for t in protocol.targets:
            v = t.value(summary)
            met = t.met(summary)
            verdict = "no data" if met is None else ("met" if met else "**missed**")
            rows.append([t.label, t.fmt(v), t.goal_text(), t.paper, verdict])
            if met is False:
                missed.append(t)
        lines += [markdown_table(["measure", "artimap", "target", "paper", "verdict"], rows), ""]
        if missed:
            lines += ["Targets missed:", ""]
            for t in missed:
                why = protocol.failure_explanation(t, summary, records)
                lines.append(
                    f"- {t.label}: {t.fmt(t.value(summary))} against a target of "
                    f"{t.goal_text()}." + (f" {why}" if why else "")
                )
            lines.append("")
        elif all(t.met(summary) for t in protocol.targets):
            lines += ["Every target is met.", ""]
    crashed = [r for r in records if r.crashed]
    if crashed:
        lines += ["## Crashed trials", ""]
        lines += [
            markdown_table(
                ["trial", "error"],
                [[f"`{r.trial_id}`", (r.error or "").replace("|", "/")[:200]] for r in crashed],
            ),
            "",
        ]
    body = protocol.report(summary, records)
    if body:
        lines += [body.rstrip(), ""]
    if plots:
        lines += ["## Plots", ""]
        lines += [f"![{p.stem}]({p.name})" for p in plots]
        lines.append("")
    return "\n".join(lines)
