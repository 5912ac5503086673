"""``artimap serve --sim KITCHEN --http`` serves the operator page beside SPARQL."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import urllib.request

import pytest

from tests.robot_iface.service.helpers import REPO, free_port

pytestmark = [pytest.mark.sim, pytest.mark.net]


def test_serve_with_a_simulated_robot_mounts_the_operator_page() -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robot_iface.cli",
            "serve",
            "--map",
            "memory:",
            "--zenoh-listen",
            f"tcp/127.0.0.1:{free_port()}",
            "--http",
            "127.0.0.1:0",
            "--sim",
            "kitchen2",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 180)
        line = proc.stdout.readline() if ready else ""
        assert line, proc.stderr.read() if proc.poll() is not None and proc.stderr else "no ready"
        info = json.loads(line)
        assert info["operator"] == info["http"] + "/"
        with urllib.request.urlopen(info["operator"], timeout=30) as resp:
            page = resp.read().decode()
            assert resp.status == 200
        assert "<html" in page.lower()
        # commands need a credential with the task scope: none is configured, so refused
        req = urllib.request.Request(
            info["http"] + "/api/stop",
            data=b"{}",
            method="POST",
            headers={"Content-Type": "application/json"},
        )
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=30)
        assert err.value.code in {401, 403}
    finally:
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
    assert code == 0, proc.stderr.read() if proc.stderr else ""
