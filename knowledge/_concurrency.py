"""Which model is an object's current one when robots learn it at the same time.

The rule (``model_preference``), applied when two models compete for ``am:hasModel``:

1. the source: taught (an operator chose it) > learned > prior;
2. more evidence: the number of inlier poses of the fit (``n_poses x inlier_ratio``);
3. a better fit: the higher posterior among the candidate model kinds;
4. the newer observation: the later end of the episodes that learned (or used) the model;
5. the model IRI (so every process picks the same winner).

Two models compete when a write brings a model whose learning episode (an episode in the
same write naming it, ``EpisodeRecord.model``) started before the object's current model
was written: the writer could not have seen that model. A model written after the current
one was in the map (re-learning after the robot found it wrong) or written without an
episode replaces it, as every write does. The loser stays in the map as history
(``am:modelOf``) and every episode is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime

__all__ = ["SOURCE_RANK", "ModelEvidence", "model_preference"]

#: Rank of a model's source in the rule (higher wins).
SOURCE_RANK = {"taught": 2, "learned": 1, "prior": 0}


@dataclass(frozen=True, slots=True, eq=False)
class ModelEvidence:
    """What the rule compares of one model.

    Attributes
    ----------
    iri : the model.
    source : ``"learned"``, ``"prior"`` or ``"taught"`` (None: unknown, ranks lowest).
    n_poses, inlier_ratio, posterior : its fit quality (None where not recorded).
    observed : end of the latest episode that learned or used it (None: none).
    """

    iri: str
    source: str | None = None
    n_poses: int | None = None
    inlier_ratio: float | None = None
    posterior: float | None = None
    observed: datetime | None = None

    @property
    def inlier_poses(self) -> float:
        """``n_poses x inlier_ratio`` (the ratio counts as 1 when not recorded); 0 if unknown."""
        if self.n_poses is None:
            return 0.0
        ratio = 1.0 if self.inlier_ratio is None else self.inlier_ratio
        return float(self.n_poses) * float(ratio)

    def key(self) -> tuple[int, float, float, float, str]:
        """Sort key of the rule: the larger key wins."""
        return (
            SOURCE_RANK.get(self.source or "", -1),
            round(self.inlier_poses, 6),
            -math.inf if self.posterior is None else float(self.posterior),
            -math.inf if self.observed is None else self.observed.timestamp(),
            self.iri,
        )


def model_preference(*candidates: ModelEvidence) -> ModelEvidence:
    """The model the rule makes current among ``candidates`` (see the module docstring)."""
    if not candidates:
        raise ValueError("model_preference needs at least one candidate")
    return max(candidates, key=ModelEvidence.key)
