"""End to end: the operator page in headless Chromium against a served simulated kitchen.

Teach a drawer (desktop size, mouse) and a door (phone size, touch) by clicks at pixels
computed from the simulator's ground truth, then close and open them again from a handle
click alone; the opening is checked in the simulator. One screenshot per step is saved
under ``$ARTIMAP_TEST_ARTEFACTS`` (default: pytest's temporary directory).

Needs Debian's ``chromium`` (``./dev.sh setup`` installs it when run as root) and the
``playwright`` Python package; no browser is downloaded.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .helpers import TOKEN, Served, served_kitchen, truth_pixels

pytestmark = [pytest.mark.sim, pytest.mark.net, pytest.mark.slow]

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
TASK_TIMEOUT_MS = 240_000


@pytest.fixture
def served() -> Iterator[Served]:
    """A fresh kitchen per test: each teaches on an empty map and an untouched world."""
    with served_kitchen("kitchen2") as s:
        yield s


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    assert Path(CHROMIUM).exists(), (
        "the browser tests need Debian's chromium at /usr/bin/chromium: run ./dev.sh setup "
        "as root (apt-get install chromium)"
    )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory: pytest.TempPathFactory) -> Path:
    env = os.environ.get("ARTIMAP_TEST_ARTEFACTS")
    out = Path(env) / "operator" if env else tmp_path_factory.mktemp("operator-screens")
    out.mkdir(parents=True, exist_ok=True)
    print(f"operator page screenshots in {out}")
    return out


class Operator:
    """The page as an operator uses it, clicking at image pixels."""

    def __init__(self, page: Any, served: Served, shots: Path, *, touch: bool) -> None:
        self.page, self.served, self.shots, self.touch = page, served, shots, touch
        self.n = 0

    def shot(self, name: str) -> None:
        self.n += 1
        path = self.shots / f"{self.page.viewport_size['width']}px-{self.n:02d}-{name}.png"
        self.page.screenshot(path=str(path), full_page=True)
        assert path.stat().st_size > 1000

    def open(self) -> None:
        self.page.goto(self.served.url + "/")
        if not self.page.evaluate("document.getElementById('settings').open"):
            self.press("#settings summary")
        self.page.fill("#token", TOKEN)
        self.page.dispatch_event("#token", "change")
        self.wait_frame(None)

    def frame(self) -> dict[str, Any]:
        return dict(self.page.evaluate("window.artimap.frame"))

    def wait_frame(self, old: str | None) -> None:
        self.page.wait_for_function(
            "(old) => window.artimap.frame && window.artimap.frame.frame !== old "
            "&& !window.artimap.busy",
            arg=old,
            timeout=60_000,
        )

    def refresh(self) -> None:
        old = self.frame()["frame"]
        self.page.click("#refresh")
        self.wait_frame(old)

    def click_pixel(self, uv: list[float]) -> None:
        box = self.page.locator("#overlay").bounding_box()
        f = self.frame()
        x = box["x"] + uv[0] / f["width"] * box["width"]
        y = box["y"] + uv[1] / f["height"] * box["height"]
        if self.touch:
            self.page.touchscreen.tap(x, y)
        else:
            self.page.mouse.click(x, y)

    def press(self, selector: str) -> None:
        if self.touch:
            self.page.tap(selector)
        else:
            self.page.click(selector)

    def message(self) -> str:
        return str(self.page.inner_text("#message"))

    def run_task(self, button: str) -> dict[str, Any]:
        """Press a command button and wait until its task has ended and the image is new."""
        before = self.page.evaluate("window.artimap.task && window.artimap.task.id")
        frame = self.frame()["frame"]
        self.press(button)
        self.page.wait_for_function(
            "(args) => { const s = window.artimap; return s.task && s.task.id !== args[0] "
            "&& s.task.state !== 'running' && !s.busy && s.frame.frame !== args[1]; }",
            arg=[before, frame],
            timeout=TASK_TIMEOUT_MS,
        )
        return dict(self.page.evaluate("window.artimap.task"))

    def teach(self, object_id: str, model: str) -> dict[str, Any]:
        px = truth_pixels(self.served, self.frame(), object_id)
        self.click_pixel(px["corners"][0])
        self.click_pixel(px["corners"][1])
        self.page.wait_for_function("document.body.dataset.selected !== ''", timeout=30_000)
        self.shot(f"{object_id}-selected")
        self.click_pixel(px["handle"])
        self.page.wait_for_function("window.artimap.handlePoint !== null", timeout=30_000)
        self.press(f"[data-model={model}]")
        self.shot(f"{object_id}-handle-and-model")
        task = self.run_task("#teach")
        self.shot(f"{object_id}-taught")
        return task

    def operate(self, object_id: str, action: str) -> dict[str, Any]:
        self.press("#mode-repeat")
        px = truth_pixels(self.served, self.frame(), object_id)
        self.click_pixel(px["handle"])
        self.page.wait_for_function("!document.querySelector('#open').disabled", timeout=30_000)
        self.shot(f"{object_id}-{action}-clicked")
        task = self.run_task(f"#{action}")
        self.shot(f"{object_id}-{action}-done")
        self.press("#mode-teach")
        return task


def test_teach_a_drawer_with_the_mouse_then_close_it_by_a_click(
    served: Served, browser: Any, artefacts: Path
) -> None:
    served.stand_in_front("drawer_pots", 1.0)
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    op = Operator(page, served, artefacts, touch=False)
    op.open()
    op.shot("drawer-start")
    assert "door candidate" in op.message()
    # a bad click first: corners on no candidate are refused, nothing is selected
    op.click_pixel([8, 8])
    op.click_pixel([60, 30])
    page.wait_for_function(
        "document.querySelector('#message').textContent.includes('not the diagonal')"
    )
    assert page.get_attribute("body", "data-selected") == ""
    op.shot("drawer-bad-corners")
    task = op.teach("drawer_pots", "drawer")
    assert task["state"] == "succeeded", task
    assert served.opening("drawer_pots") > 0.3
    # the taught drawer is drawn as known
    assert op.frame()["known"]
    served.stand_in_front("drawer_pots", 1.0)
    op.refresh()
    task = op.operate("drawer_pots", "close")
    assert task["state"] == "succeeded", task
    assert served.opening("drawer_pots") < 0.03
    page.close()


def test_teach_a_door_by_touch_on_a_phone_then_close_and_open_it(
    served: Served, browser: Any, artefacts: Path
) -> None:
    served.stand_in_front("door_right_hinged", 1.1)
    context = browser.new_context(
        viewport={"width": 390, "height": 844}, has_touch=True, is_mobile=True
    )
    page = context.new_page()
    op = Operator(page, served, artefacts, touch=True)
    op.open()
    op.shot("door-start")
    task = op.teach("door_right_hinged", "right_hinge")
    assert task["state"] == "succeeded", task
    assert served.opening("door_right_hinged") > 1.0  # radians
    # the robot observed the motion: a learned model replaced the taught one
    assert "replaces the taught one" in task["message"], task
    current = served.web.map.current_model(task["object"])
    assert current is not None and current.source == "learned" and current.kind == "revolute"
    served.stand_in_front("door_right_hinged", 1.1)
    op.refresh()
    task = op.operate("door_right_hinged", "close")
    assert task["state"] == "succeeded", task
    assert abs(served.opening("door_right_hinged")) < 0.1
    served.stand_in_front("door_right_hinged", 1.1)
    op.refresh()
    task = op.operate("door_right_hinged", "open")
    assert task["state"] == "succeeded", task
    assert "similarity" in task["message"] or task["message"].startswith("open")
    assert served.opening("door_right_hinged") > 1.0
    context.close()
