"""Run a protocol's trials as independent jobs in worker processes; write the outputs.

Each trial runs in its own child process (from a forkserver where the platform has one, so
threads of the calling process cannot deadlock it), at most ``workers`` at a time. A trial that raises, dies (a segfault in a
native library) or overruns its time limit is recorded as crashed; the run goes on. Every
record is appended to ``DIR/trials.jsonl`` the moment its trial ends, so ``resume``
continues an interrupted run with the trials not recorded yet. The tables, the report and
the plots are computed from the records alone (:func:`write_outputs`).
"""

from __future__ import annotations

import importlib
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import IO, Any

from articulation.errors import InvalidInputError
from robot_iface.eval._protocol import EvalProtocol, ProtocolUnavailableError, get_protocol
from robot_iface.eval._records import (
    COMPLETED,
    CRASHED,
    TRIALS_FILE,
    TrialRecord,
    TrialSpec,
    append_record,
    jsonable,
    read_records,
    select_trials,
    unique_ids,
)
from robot_iface.eval._report import render_report

__all__ = ["Progress", "RunResult", "run_protocol", "spread_order", "write_outputs"]

RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"
REPORT_FILE = "report.md"
LOG_DIR = "logs"


class Progress:
    """A progress bar with an ETA on a text stream (stderr by default).

    On a terminal the bar redraws in place; otherwise one line is printed per finished trial.
    """

    def __init__(
        self, total: int, *, done: int = 0, label: str = "eval", stream: IO[str] | None = None
    ) -> None:
        self.total = total
        self.done = done
        self.crashed = 0
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self._start = time.monotonic()
        self._start_done = done
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def eta_s(self) -> float | None:
        """Seconds left at the rate of this session, None before the first trial ends."""
        finished = self.done - self._start_done
        if finished <= 0:
            return None
        rate = finished / max(time.monotonic() - self._start, 1e-9)
        return (self.total - self.done) / rate

    def line(self) -> str:
        """The bar as one line of text."""
        width = 30
        frac = self.done / self.total if self.total else 1.0
        fill = round(width * frac)
        eta = self.eta_s()
        elapsed = time.monotonic() - self._start
        return (
            f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
            f"{100 * frac:3.0f}%  elapsed {_hms(elapsed)}  "
            f"ETA {'--:--' if eta is None else _hms(eta)}  crashed {self.crashed}"
        )

    def update(self, *, crashed: bool = False) -> None:
        """One more trial finished."""
        self.done += 1
        self.crashed += int(crashed)
        self.draw()

    def draw(self) -> None:
        """Write the bar."""
        if self._tty:
            self.stream.write("\r" + self.line())
        else:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(seconds: float) -> str:
    s = round(seconds)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:d}:{s:02d}"


@dataclass(frozen=True, slots=True, eq=False)
class RunResult:
    """What a run left in its folder.

    Attributes
    ----------
    out_dir : the run's folder.  records : every recorded trial of the selection.
    ran : how many trials this call ran (the rest were recorded before, ``resume``).
    summary : the tables written to ``summary.json``.  files : the files written.
    """

    out_dir: Path
    records: list[TrialRecord]
    ran: int
    summary: dict[str, Any]
    files: list[Path]


def _child(protocol: EvalProtocol, spec: TrialSpec, conn: Connection, log_path: str) -> None:
    """Body of a worker process: run one trial, send ("ok", result) or ("error", text)."""
    try:
        fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        # native libraries (PyBullet, EGL) print on the C streams: keep them off the bar
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
        sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
    except OSError:
        pass
    try:
        result = protocol.run_trial(spec)
        payload: tuple[str, Any] = ("ok", jsonable(result))
        json.dumps(payload[1], allow_nan=False)  # fail here, in the child, if not JSON
    except BaseException as exc:
        text = "".join(traceback.format_exception(exc))
        print(text, file=sys.stderr)
        payload = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(payload)
    finally:
        conn.close()


def _code_version() -> dict[str, Any] | None:
    """The git commit of the code and whether its files differ from it (None outside git)."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if commit.returncode != 0:
        return None
    return {"commit": commit.stdout.strip(), "modified_files": status.stdout.split()[1::2]}


#: Seconds the preparation child may take before it is killed (the trials then prepare).
PREPARE_TIMEOUT_S = 900.0


def _prepare(protocol: EvalProtocol) -> None:
    """Run ``protocol.prepare`` in a child process: native state it creates (a renderer
    context, threads) must not be inherited by the forked trial workers."""
    proc = _context().Process(target=protocol.prepare, daemon=True)
    proc.start()
    proc.join(PREPARE_TIMEOUT_S)
    if proc.is_alive():
        proc.kill()
        proc.join()
    if proc.exitcode != 0:
        print(
            f"eval {protocol.name}: preparation failed (exit code {proc.exitcode}); "
            "the trials will do it themselves",
            file=sys.stderr,
        )


def _context() -> Any:
    # A fork of a process that runs threads (zenoh, rerun, a renderer) can deadlock the
    # child on a lock some thread held at the fork; forkserver forks from a clean,
    # single-threaded server process instead.
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises ``KeyboardInterrupt`` here, so a terminated run still kills its trial
    processes (the pool's ``finally``) instead of leaving them running unsupervised."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt(f"terminated by signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_pool(  # noqa: PLR0917
    protocol: EvalProtocol,
    todo: Sequence[TrialSpec],
    workers: int,
    trials_path: Path,
    log_dir: Path,
    progress: Progress,
) -> None:
    ctx = _context()
    pending = list(todo)
    active: dict[Any, tuple[Any, Connection, TrialSpec, float]] = {}
    messages: dict[int, tuple[str, Any]] = {}
    closed: set[int] = set()
    try:
        while pending or active:
            while pending and len(active) < workers:
                spec = pending.pop(0)
                recv, send = ctx.Pipe(duplex=False)
                log = log_dir / f"trial-{spec.index:04d}.log"
                proc = ctx.Process(
                    target=_child, args=(protocol, spec, send, str(log)), daemon=True
                )
                proc.start()
                send.close()
                active[proc.sentinel] = (proc, recv, spec, time.monotonic())
            conns = [v[1] for v in active.values() if id(v[1]) not in closed]
            ready = wait([*active.keys(), *conns], timeout=1.0)
            for obj in ready:
                if isinstance(obj, Connection):
                    key = id(obj)
                    try:
                        messages[key] = obj.recv()
                    except (EOFError, OSError):
                        closed.add(key)  # died without a word: the exit code tells
            now = time.monotonic()
            for sentinel, (proc, recv, spec, t0) in list(active.items()):
                timed_out = now - t0 > protocol.trial_timeout_s
                if not timed_out and proc.is_alive():
                    continue
                if timed_out and proc.is_alive():
                    proc.kill()
                proc.join()
                msg = messages.pop(id(recv), None)
                if msg is None and id(recv) not in closed and recv.poll():
                    try:
                        msg = recv.recv()
                    except (EOFError, OSError):
                        msg = None
                closed.discard(id(recv))
                recv.close()
                del active[sentinel]
                if msg is not None and msg[0] == "ok":
                    rec = TrialRecord(
                        spec.trial_id,
                        spec.index,
                        spec.seed,
                        spec.params,
                        COMPLETED,
                        msg[1],
                        None,
                        now - t0,
                    )
                else:
                    if msg is not None:
                        error = str(msg[1])
                    elif timed_out:
                        error = f"timed out after {protocol.trial_timeout_s:g} s"
                    else:
                        error = f"the worker process died (exit code {proc.exitcode})"
                    rec = TrialRecord(
                        spec.trial_id, spec.index, spec.seed, spec.params, CRASHED, None, error,
                        now - t0,
                    )  # fmt: skip
                append_record(trials_path, rec)
                progress.update(crashed=rec.crashed)
    finally:
        for proc, recv, _, _ in active.values():
            if proc.is_alive():
                proc.kill()
            proc.join()
            recv.close()


def run_protocol(
    protocol: str | EvalProtocol,
    out_dir: Path,
    *,
    trials: int | None = None,
    workers: int = 1,
    seed: int = 0,
    resume: bool = False,
    progress_stream: IO[str] | None = None,
) -> RunResult:
    """Run a protocol's trials and write ``trials.jsonl``, ``summary.json``, ``report.md``
    and the plots into ``out_dir``.

    Parameters
    ----------
    protocol : a registered protocol's name, or an instance.
    trials : run an even spread of this many of the protocol's trials (default: all).
    workers : trials run at once, each in its own process.
    seed : the run seed; each trial's seed derives from it and the trial's index.
    resume : continue a run in ``out_dir``: trials already recorded are not run again.

    Raises
    ------
    InvalidInputError
        Bad arguments, or ``out_dir`` holds another run (without ``resume``, or with other
        settings).
    ProtocolUnavailableError
        The protocol needs something this build lacks (a note is written to the report).
    """
    proto = get_protocol(protocol) if isinstance(protocol, str) else protocol
    if workers < 1:
        raise InvalidInputError(f"--workers must be >= 1 (got {workers})")
    if trials is not None and trials < 1:
        raise InvalidInputError(f"--trials must be >= 1 (got {trials})")
    out = Path(out_dir)
    try:
        proto.check_available()
    except ProtocolUnavailableError as exc:
        out.mkdir(parents=True, exist_ok=True)
        (out / REPORT_FILE).write_text(
            f"# {proto.title or proto.name}\n\nNot run: {exc}\n", encoding="utf-8"
        )
        raise
    specs = proto.trial_specs(seed)
    unique_ids(specs)
    selected = select_trials(specs, trials)
    run_info: dict[str, Any] = {"protocol": proto.name, "seed": int(seed), "trials": len(selected)}
    trials_path = out / TRIALS_FILE
    run_path = out / RUN_FILE
    if run_path.exists() or trials_path.exists():
        if not resume:
            raise InvalidInputError(
                f"{out} already holds a run; pass --resume to continue it or choose another --out"
            )
        if run_path.exists():
            before = json.loads(run_path.read_text(encoding="utf-8"))
            if before != run_info:
                raise InvalidInputError(
                    f"--resume needs the same protocol, seed and trials as the run in {out} "
                    f"(it has {before}, got {run_info})"
                )
    out.mkdir(parents=True, exist_ok=True)
    run_path.write_text(json.dumps(run_info, indent=2) + "\n", encoding="utf-8")
    code = _code_version()
    if code is not None:
        with (out / "code.jsonl").open("a", encoding="utf-8") as fh:
            fh.write(json.dumps({"started": time.time(), **code}) + "\n")
    wanted = {s.trial_id for s in selected}
    done = {r.trial_id for r in read_records(trials_path, repair=True) if r.trial_id in wanted}
    # run in an even-spread order: an interrupted run is still a fair sample of the protocol
    todo = [s for s in spread_order(selected) if s.trial_id not in done]
    progress = Progress(
        len(selected), done=len(done), label=f"eval {proto.name}", stream=progress_stream
    )
    if todo:
        log_dir = out / LOG_DIR
        log_dir.mkdir(exist_ok=True)
        for module in proto.preload:
            importlib.import_module(module)
        # the forkserver (started by the first child) imports them too, once, so every
        # trial forks with the same code even if files change during the run
        mp.set_forkserver_preload([type(proto).__module__, *proto.preload])
        _prepare(proto)
        progress.draw()
        try:
            with _terminate_as_interrupt():
                _run_pool(proto, todo, workers, trials_path, log_dir, progress)
        finally:
            progress.close()
    summary, files = write_outputs(proto, out, seed=seed, wanted=wanted)
    records = [r for r in read_records(trials_path) if r.trial_id in wanted]
    return RunResult(out, records, len(todo), summary, files)


def spread_order(specs: Sequence[TrialSpec]) -> list[TrialSpec]:
    """``specs`` reordered so that every prefix spreads evenly over the whole list."""
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    return sorted(specs, key=lambda s: (specs.index(s) * golden) % 1.0)


def write_outputs(
    protocol: str | EvalProtocol,
    out_dir: Path,
    *,
    seed: int | None = None,
    wanted: set[str] | None = None,
) -> tuple[dict[str, Any], list[Path]]:
    """Compute the tables from ``out_dir/trials.jsonl`` alone and write the summary, the
    report and the plots. Returns the summary and the files written.

    ``seed`` and the planned number of trials default to those in ``out_dir/run.json``.
    """
    proto = get_protocol(protocol) if isinstance(protocol, str) else protocol
    out = Path(out_dir)
    records = read_records(out / TRIALS_FILE)
    if wanted is not None:
        records = [r for r in records if r.trial_id in wanted]
    info: dict[str, Any] = {}
    if (out / RUN_FILE).exists():
        info = json.loads((out / RUN_FILE).read_text(encoding="utf-8"))
    summary: dict[str, Any] = {
        "run": {
            "protocol": proto.name,
            "seed": seed if seed is not None else info.get("seed"),
            "planned": int(info.get("trials", len(records))),
            "trials": len(records),
            "completed": sum(not r.crashed for r in records),
            "crashed": sum(r.crashed for r in records),
            "seconds": round(sum(r.seconds for r in records), 1),
        }
    }
    code_path = out / "code.jsonl"
    if code_path.exists():
        summary["run"]["code"] = [
            json.loads(line) for line in code_path.read_text("utf-8").splitlines() if line.strip()
        ]
    summary.update(proto.tables(records))
    summary = jsonable(summary)
    files = [out / SUMMARY_FILE, out / REPORT_FILE]
    files[0].write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    plots = proto.plots(summary, records, out)
    files[1].write_text(render_report(proto, summary, records, plots), encoding="utf-8")
    return summary, [*files, *plots]


def load_summary(out_dir: Path) -> Mapping[str, Any]:
    """Read ``summary.json`` of a run."""
    data: Mapping[str, Any] = json.loads((Path(out_dir) / SUMMARY_FILE).read_text("utf-8"))
    return data
