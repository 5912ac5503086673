"""The evaluation framework: worker processes, crash isolation, resume, tables from records."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from articulation.errors import InvalidInputError
from robot_iface.cli import main
from robot_iface.eval import (
    EvalProtocol,
    Progress,
    ProtocolUnavailableError,
    Target,
    TrialRecord,
    TrialSpec,
    get_protocol,
    protocol_names,
    rate_row,
    read_records,
    run_protocol,
    write_outputs,
)
from robot_iface.eval._protocol import _REGISTRY
from robot_iface.eval._records import select_trials
from robot_iface.eval._runner import spread_order


class Toy(EvalProtocol):
    """Trial i succeeds when i is even; trial 3 raises, trial 5 kills its own process."""

    name = "toy"
    title = "Toy protocol"
    targets = (Target("success rate", ("overall", "rate"), ">=", 0.9, "50 %"),)
    trial_timeout_s = 30.0

    def __init__(self, n: int = 8) -> None:
        self.n = n

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        return [TrialSpec(f"t{i}", i, seed * 100 + i, {"i": i}) for i in range(self.n)]

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        i = int(spec.params["i"])
        if i == 3:
            raise RuntimeError("trial three always fails")
        if i == 5:
            os._exit(7)  # a native crash: the process dies without a word
        return {"success": i % 2 == 0, "pid": os.getpid(), "value": 0.5 * i}

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        ok = sum(bool(r.result and r.result["success"]) for r in records)
        return {"overall": rate_row(len(records), ok)}

    def failure_explanation(self, target, summary, records) -> str:
        return f"{sum(r.crashed for r in records)} trials crashed."


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def test_trials_run_in_processes_and_crashes_are_recorded(tmp_path: Path) -> None:
    err = io.StringIO()
    res = run_protocol(Toy(), tmp_path / "run", workers=2, seed=1, progress_stream=err)
    recs = {r.trial_id: r for r in res.records}
    assert len(recs) == 8 and res.ran == 8
    assert recs["t3"].crashed and "trial three always fails" in (recs["t3"].error or "")
    assert recs["t5"].crashed and "exit code 7" in (recs["t5"].error or "")
    assert all(not recs[f"t{i}"].crashed for i in (0, 1, 2, 4, 6, 7))
    assert len({recs[f"t{i}"].result["pid"] for i in (0, 1, 2, 4)}) == 4  # one process each
    assert os.getpid() not in {r.result["pid"] for r in res.records if r.result}
    assert recs["t2"].seed == 102
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    # trials 0, 2, 4, 6 succeed; the two crashed trials count as failures
    assert summary["overall"] == {"trials": 8, "successes": 4, "rate": 0.5}
    assert summary["run"]["crashed"] == 2
    assert len(summary["run"]["code"][0]["commit"]) == 40  # the code the run ran
    report = (tmp_path / "run" / "report.md").read_text()
    assert "**missed**" in report and "2 trials crashed." in report
    assert "`t3`" in report and "| 50 % |" in report and "Code: commit `" in report
    bar = err.getvalue().splitlines()
    assert bar[-1].startswith("eval toy [") and "8/8" in bar[-1] and "crashed 2" in bar[-1]
    assert "ETA" in bar[1]


def test_tables_come_from_the_records_only(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run_protocol(Toy(4), out, workers=2)
    before = json.loads((out / "summary.json").read_text())["overall"]
    assert before == {"trials": 4, "successes": 2, "rate": 0.5}
    lines = _lines(out / "trials.jsonl")
    for rec in lines:
        if rec["trial"] == "t1":
            rec["result"]["success"] = True  # change one trial by hand
    (out / "trials.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    summary, files = write_outputs(Toy(4), out)
    assert summary["overall"] == {"trials": 4, "successes": 3, "rate": 0.75}
    assert json.loads((out / "summary.json").read_text())["overall"]["successes"] == 3
    assert out / "report.md" in files


def test_resume_runs_only_what_is_missing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run_protocol(Toy(6), out, workers=2, seed=2)
    lines = _lines(out / "trials.jsonl")
    kept = [x for x in lines if x["trial"] not in ("t0", "t4")]
    # an interrupted run: two trials never recorded, the last line cut off mid-write
    text = "".join(json.dumps(x) + "\n" for x in kept) + '{"trial": "t4", "ind'
    (out / "trials.jsonl").write_text(text)
    with pytest.raises(InvalidInputError, match="--resume"):
        run_protocol(Toy(6), out, seed=2)
    with pytest.raises(InvalidInputError, match="same protocol, seed"):
        run_protocol(Toy(6), out, seed=3, resume=True)
    res = run_protocol(Toy(6), out, seed=2, resume=True, progress_stream=io.StringIO())
    assert res.ran == 2
    after = {x["trial"]: x for x in _lines(out / "trials.jsonl")}
    assert sorted(after) == [f"t{i}" for i in range(6)]
    old = {x["trial"]: x for x in kept}
    assert all(after[k]["result"] == old[k]["result"] for k in old)  # not run again
    again = run_protocol(Toy(6), out, seed=2, resume=True, progress_stream=io.StringIO())
    assert again.ran == 0 and again.summary["overall"]["trials"] == 6


def test_trial_selection_and_records(tmp_path: Path) -> None:
    specs = [TrialSpec(f"s{i}", i, i) for i in range(10)]
    assert [s.index for s in select_trials(specs, 3)] == [0, 3, 6]
    assert len(select_trials(specs, None)) == 10 and len(select_trials(specs, 50)) == 10
    with pytest.raises(InvalidInputError, match=">= 1"):
        select_trials(specs, 0)
    bad = tmp_path / "trials.jsonl"
    bad.write_text('{"trial": "a"}\n{"trial": "b", "index": 1}\n')
    with pytest.raises(InvalidInputError, match="line 1"):
        read_records(bad)
    with pytest.raises(InvalidInputError, match="workers"):
        run_protocol(Toy(2), tmp_path / "x", workers=0)


def test_progress_line_has_an_eta() -> None:
    out = io.StringIO()
    p = Progress(4, label="eval x", stream=out)
    assert "ETA --:--" in p.line()
    p.update()
    p.update(crashed=True)
    assert "2/4" in out.getvalue().splitlines()[-1] and "crashed 1" in p.line()
    assert p.eta_s() is not None and p.eta_s() >= 0


class Unavailable(Toy):
    """A protocol whose world this build lacks."""

    name = "unavailable"

    def check_available(self) -> None:
        raise ProtocolUnavailableError("the toy world is not available in this build")


def test_registry_and_unavailable_protocols(tmp_path: Path, capsys, monkeypatch) -> None:
    assert protocol_names() == ("cabinets", "doors", "handles", "teach-repeat")
    with pytest.raises(InvalidInputError, match="unknown protocol"):
        get_protocol("nope")
    monkeypatch.setitem(_REGISTRY, "unavailable", Unavailable)
    with pytest.raises(ProtocolUnavailableError, match="toy world is not available"):
        run_protocol("unavailable", tmp_path / "d")
    assert "toy world is not available" in (tmp_path / "d" / "report.md").read_text()
    assert not (tmp_path / "d" / "summary.json").exists()  # no numbers made up
    code = main(["eval", "--protocol", "unavailable", "--out", str(tmp_path / "d2")])
    err = capsys.readouterr().err
    assert code == 2 and "toy world is not available in this build" in err
    assert err.count("\n") == 1


def test_spread_order_and_report_only(tmp_path: Path, capsys) -> None:
    specs = [TrialSpec(f"s{i}", i, i) for i in range(10)]
    order = [s.index for s in spread_order(specs)]
    assert sorted(order) == list(range(10)) and order[:3] == [0, 5, 2]
    assert max(order[:4]) - min(order[:4]) >= 6  # an early stop still spans the protocol
    out = tmp_path / "run"
    run_protocol(Toy(4), out, workers=2)
    lines = _lines(out / "trials.jsonl")[:2]  # as if interrupted after two trials
    (out / "trials.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    summary, _ = write_outputs(Toy(4), out)
    assert summary["run"]["planned"] == 4 and summary["run"]["trials"] == 2
    assert "Incomplete run: 2 of 4 planned trials" in (out / "report.md").read_text()
    assert (
        main(["eval", "--protocol", "handles", "--out", str(tmp_path / "none"), "--report-only"])
        == 2
    )
    assert "nothing to report" in capsys.readouterr().err


_SLOW_RUN = """
import os, sys, time
from pathlib import Path
from robot_iface.eval import EvalProtocol, TrialSpec, rate_row, run_protocol


class Slow(EvalProtocol):
    name = "slow"
    title = "Slow toy protocol"
    targets = ()
    trial_timeout_s = 120.0

    def trial_specs(self, seed):
        return [TrialSpec(f"t{i}", i, i, {"i": i}) for i in range(4)]

    def run_trial(self, spec):
        Path(sys.argv[2], f"pid-{os.getpid()}").write_text("")
        time.sleep(60)
        return {"success": True}

    def tables(self, records):
        return {"overall": rate_row(len(records), len(records))}


if __name__ == "__main__":
    run_protocol(Slow(), Path(sys.argv[1]), workers=2)
"""


def test_a_terminated_run_leaves_no_trial_process_behind(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "slow_run.py"
    script.write_text(_SLOW_RUN)
    pids_dir = tmp_path / "pids"
    pids_dir.mkdir()
    repo = Path(__file__).resolve().parents[3]
    env = {**os.environ, "PYTHONPATH": str(repo)}
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "run"), str(pids_dir)],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while len(list(pids_dir.iterdir())) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.2)
        pids = [int(p.name.split("-")[1]) for p in pids_dir.iterdir()]
        assert len(pids) == 2, "two trials should be running"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        # a zombie (exited, not yet reaped by its forkserver) counts as gone
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"

    deadline = time.monotonic() + 30
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in pids), "trial processes outlived the terminated run"
    # nothing was recorded for the killed trials: --resume runs them again
    trials = tmp_path / "run" / "trials.jsonl"
    assert not trials.exists() or not trials.read_text().strip()
