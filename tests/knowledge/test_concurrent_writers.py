"""Two robots learning the same object at once: both episodes kept, the current model chosen
by the documented rule (knowledge._concurrency), whatever the write order."""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime, timedelta

import pytest

from knowledge import EpisodeRecord, FitQuality, ModelRecord, PrismaticParameters, SemanticMap
from knowledge._concurrency import ModelEvidence, model_preference
from tests.knowledge.conftest import EX, drawer, handle

OBJ = EX + "drawer1"


def learned(obj: str, name: str, n_poses: int, *, posterior: float = 0.9) -> ModelRecord:
    return ModelRecord(
        f"{obj}/model/{name}",
        obj,
        "prismatic",
        PrismaticParameters((1.03, 0.5, 0.75), (1.0, 0.0, 0.0)),
        (0.0, 0.4),
        "learned",
        FitQuality(posterior, 0.9, n_poses),
    )


def explore_episode(model: ModelRecord, robot: str, start: datetime) -> EpisodeRecord:
    return EpisodeRecord(
        f"{model.iri}/episode",
        model.object,
        "explore",
        robot,
        start,
        start + timedelta(seconds=20),
        "succeeded",
        configuration_reached=0.4,
        model=model.iri,
    )


def test_the_rule() -> None:
    t = datetime(2026, 1, 1, tzinfo=UTC)
    few = ModelEvidence("urn:a", "learned", 50, 0.9, 0.99, t)
    many = ModelEvidence("urn:b", "learned", 200, 0.9, 0.6, t)
    taught = ModelEvidence("urn:c", "taught", 10, None, None, None)
    prior = ModelEvidence("urn:d", "prior", 1000, 1.0, 1.0, t)
    assert model_preference(few, many) is many  # more inlier poses
    assert model_preference(many, few) is many  # whatever the order
    assert model_preference(few, many, taught, prior) is taught  # source first
    assert model_preference(few, prior) is few
    better_fit = ModelEvidence("urn:e", "learned", 50, 0.9, 0.999, t)
    assert model_preference(few, better_fit) is better_fit  # then the posterior
    newer = ModelEvidence("urn:f", "learned", 50, 0.9, 0.99, t + timedelta(seconds=1))
    assert model_preference(newer, few) is newer  # then the newer observation
    twin = ModelEvidence("urn:z", "learned", 50, 0.9, 0.99, t)
    assert model_preference(twin, few) is twin and model_preference(few, twin) is twin  # IRI
    with pytest.raises(ValueError):
        model_preference()


@pytest.mark.parametrize("strong_writes_first", [True, False])
def test_two_threads_learning_one_object_at_once(strong_writes_first: bool) -> None:
    with SemanticMap.open("memory:") as smap:
        smap.add(drawer(), handle(OBJ))
        started = threading.Barrier(2)
        errors: list[BaseException] = []

        def robot(name: str, n_poses: int, delay_s: float) -> None:
            try:
                start = datetime.now(UTC)
                started.wait(10)  # both are learning now
                time.sleep(delay_s)
                model = learned(OBJ, name, n_poses)
                smap.put(model, explore_episode(model, name, start), robot=name)
            except BaseException as exc:
                errors.append(exc)

        strong_delay, weak_delay = (0.0, 0.2) if strong_writes_first else (0.2, 0.0)
        threads = [
            threading.Thread(target=robot, args=("r1", 200, strong_delay)),
            threading.Thread(target=robot, args=("r2", 60, weak_delay)),
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        assert not errors
        # both episodes and both models are kept; the one with more evidence is current
        eps = {e.robot: e for e in smap.episodes(OBJ)}
        assert set(eps) == {"r1", "r2"}
        assert {m.iri for m in smap.models_of(OBJ)} == {f"{OBJ}/model/r1", f"{OBJ}/model/r2"}
        current = smap.current_model(OBJ)
        assert current is not None and current.iri == f"{OBJ}/model/r1"
        assert smap.validate() == []


def test_a_model_learned_after_the_current_one_replaces_it() -> None:
    """Re-learning (the robot saw the stored model and found it wrong) is no conflict."""
    with SemanticMap.open("memory:") as smap:
        smap.add(drawer(), handle(OBJ))
        old = learned(OBJ, "old", 500)
        smap.put(old, explore_episode(old, "r1", datetime.now(UTC) - timedelta(minutes=1)))
        time.sleep(0.01)
        new = learned(OBJ, "new", 40)
        smap.put(new, explore_episode(new, "r1", datetime.now(UTC)))
        current = smap.current_model(OBJ)
        assert current is not None and current.iri == new.iri
        # a model written without a learning episode replaces the current one too
        plain = learned(OBJ, "plain", 10)
        smap.put(plain)
        current = smap.current_model(OBJ)
        assert current is not None and current.iri == plain.iri
