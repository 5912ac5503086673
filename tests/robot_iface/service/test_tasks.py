"""Task requests and the task queue, in one process (the wire is tested in test_zenoh.py)."""

from __future__ import annotations

import json
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robot_iface.service import (
    ServiceError,
    TaskContext,
    TaskOutcome,
    TaskQueue,
    TaskRequest,
    parse_task_request,
)

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=30),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
requests = st.fixed_dictionaries(
    {},
    optional={
        "action": st.sampled_from(["open", "close", "explore", "cancel", "fly", ""]) | json_values,
        "object": st.sampled_from(["https://x/y", "no iri", "a:b>", ""]) | json_values,
        "point": st.lists(st.floats() | st.integers(), max_size=4) | json_values,
        "to": st.floats() | json_values,
        "task": st.text(max_size=12) | json_values,
    },
)


@settings(max_examples=300, deadline=None)
@given(data=requests | json_values)
def test_any_json_is_a_request_or_a_clear_error(data: object) -> None:
    try:
        req = parse_task_request(json.loads(json.dumps(data, allow_nan=True)))
    except ServiceError as err:
        assert err.code in {"bad_request", "unknown_action"} and err.message
        return
    if isinstance(req, str):
        assert req
    else:
        assert req.action in {"open", "close", "explore"}
        assert (req.object is None) != (req.point is None)
        assert req.to is None or 0.0 <= req.to <= 1.0


@pytest.mark.parametrize(
    "payload",
    [
        "https://x/y> } ; DROP ALL ; <a:b",
        'https://x/y" . ?s ?p ?o',
        "https://x/y\n} DELETE WHERE { ?s ?p ?o }",
        "https://x/{y}",
    ],
)
def test_injection_payloads_are_refused_before_any_lookup(payload: str) -> None:
    with pytest.raises(ServiceError) as err:
        parse_task_request({"action": "open", "object": payload})
    assert err.value.code == "bad_request"


class Slow:
    def __init__(self) -> None:
        self.started = threading.Event()
        self.release = threading.Event()
        self.running = 0
        self.max_running = 0
        self.lock = threading.Lock()

    def resolve(self, request: TaskRequest) -> str:
        if request.object == "https://x/missing":
            raise ServiceError("unknown_object", "missing", status=404)
        return request.object or "https://x/near"

    def __call__(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        with self.lock:
            self.running += 1
            self.max_running = max(self.max_running, self.running)
        try:
            self.started.set()
            context.progress(0.5, "half")
            while not self.release.wait(0.01):
                if context.cancelled():
                    return TaskOutcome(False, cancelled=True)
            if object_iri.endswith("crash"):
                raise RuntimeError("boom")
            return TaskOutcome(True, episode="https://x/episode")
        finally:
            with self.lock:
                self.running -= 1


def test_queue_runs_one_at_a_time_and_survives_a_crash() -> None:
    ex = Slow()
    published: list[dict] = []
    q = TaskQueue("r1", ex, publish=lambda s: published.append(s.as_json()))
    try:
        a = q.submit(TaskRequest("open", "https://x/a"))
        b = q.submit(TaskRequest("close", "https://x/crash"))
        c = q.submit(TaskRequest("explore", "https://x/c"))
        assert (a.position, b.position, c.position) == (0, 1, 2)
        with pytest.raises(ServiceError) as err:
            q.submit(TaskRequest("open", "https://x/missing"))
        assert err.value.code == "unknown_object"
        assert ex.started.wait(5)
        time.sleep(0.05)
        ex.release.set()
        assert q.wait(c.task, 10).status == "succeeded"
        assert q.status(a.task).status == "succeeded"
        crashed = q.status(b.task)
        assert crashed.status == "failed" and "boom" in (crashed.message or "")
        assert ex.max_running == 1
        seqs = [p["seq"] for p in published]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        assert [p["status"] for p in published if p["task"] == a.task] == [
            "accepted",
            "running",
            "running",
            "succeeded",
        ]
        with pytest.raises(ServiceError):
            q.status("nope")
    finally:
        q.close()
