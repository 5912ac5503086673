"""Fixtures for the knowledge tests: a small kitchen in an in-memory map."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import pytest

from articulation import Pose
from knowledge import (
    ArticulatedObjectRecord,
    EpisodeRecord,
    FitQuality,
    HandleRecord,
    ModelRecord,
    PrismaticParameters,
    RevoluteParameters,
    SemanticMap,
)

EX = "https://example.org/kitchen1/"
KITCHEN = EX + "kitchen"
T0 = datetime(2026, 1, 5, 10, 0, tzinfo=UTC)


def drawer(name: str = "drawer1", x: float = 1.0, y: float = 0.5) -> ArticulatedObjectRecord:
    return ArticulatedObjectRecord(
        EX + name, "drawer", KITCHEN, Pose((x, y, 0.7)), (0.6, 0.2, 0.5), label=name
    )


def door(name: str = "door1", x: float = 2.0, y: float = 0.5) -> ArticulatedObjectRecord:
    return ArticulatedObjectRecord(
        EX + name,
        "cabinet_door",
        KITCHEN,
        Pose.from_xyz_rpy((x, y, 1.2), (0.0, 0.0, 0.3)),
        (0.5, 0.7, 0.4),
    )


def handle(obj: str, kind: str = "bar") -> HandleRecord:
    return HandleRecord(
        obj + "/handle",
        obj,
        kind,  # type: ignore[arg-type]
        Pose.from_xyz_rpy((1.03, 0.5, 0.75), (1.5707963267948966, 0.0, 0.0)),
        specular=False,
        length=0.3,
    )


def prismatic(obj: str, n: int = 1) -> ModelRecord:
    return ModelRecord(
        f"{obj}/model/{n}",
        obj,
        "prismatic",
        PrismaticParameters((1.03, 0.5, 0.75), (1.0, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)),
        (0.0, 0.45),
        "learned",
        FitQuality(0.97, 0.93, 140),
    )


def revolute(obj: str, n: int = 1, radius: float = 0.45) -> ModelRecord:
    return ModelRecord(
        f"{obj}/model/{n}",
        obj,
        "revolute",
        RevoluteParameters(
            (2.0, 0.25, 1.2), (0.0, 0.0, 1.0), radius, (0.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0)
        ),
        (0.0, 1.6),
        "prior",
    )


def episode(
    obj: str, n: int, outcome: str = "succeeded", mode: str | None = None, minutes: int = 0
) -> EpisodeRecord:
    start = T0 + timedelta(minutes=minutes)
    return EpisodeRecord(
        f"{EX}episode/{n}",
        obj,
        "explore",
        "r1",
        start,
        start + timedelta(seconds=30),
        outcome,  # type: ignore[arg-type]
        mode,  # type: ignore[arg-type]
        0.3,
    )


@pytest.fixture
def smap() -> Iterator[SemanticMap]:
    with SemanticMap.open("memory:") as m:
        yield m


def snapshot(m: SemanticMap) -> list[str]:
    """The whole store as sorted N-Quads lines (byte-for-byte comparison)."""
    store = m.oxigraph_store
    assert store is not None
    return sorted(str(q) for q in store)
