"""Episodes in memory, for the "never opened" and "last attempt failed" queries.

On a single-process store (embedded or in-memory) ``SemanticMap`` keeps this index: built
from the store with three SELECTs on first use, then refreshed by the write path after
every committed write from the changed subjects' triples (a write that fails leaves it
untouched). It answers exactly what the named queries ``NEVER_OPENED*`` and
``LAST_ATTEMPT_FAILED*`` answer on the store (tests compare both on random maps):

- an object is *opened* once an episode acting on it (``am:actedOn``) has outcome
  ``am:Succeeded`` and action explore, open, teach or traverse;
- a target's *last attempt failed* when an episode on it has outcome ``am:Failed``, a start
  and an end time, and no episode on the same target starts later (two latest episodes at
  the same instant both count; ``SemanticMap`` keeps the first by IRI).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime

from rdflib import RDF, URIRef
from rdflib.term import Node

from knowledge._rdf import FAILURE_NAME
from knowledge._records import LastFailure
from knowledge.namespaces import ARTIMAP as AM

__all__ = ["EpisodeIndex"]

_OPENING = frozenset({str(AM.Explore), str(AM.Open), str(AM.Teach), str(AM.Traverse)})
_SUCCEEDED = str(AM.Succeeded)
_FAILED = str(AM.Failed)
_TRACKED = frozenset({AM.actedOn, AM.startTime, AM.endTime, AM.outcome, AM.action, AM.failureMode})


def _time(value: str | None) -> tuple[bool, datetime | None]:
    """(bound, parsed): an unparsable time is bound but compares with nothing (as in SPARQL)."""
    if value is None:
        return False, None
    try:
        t = datetime.fromisoformat(value)
    except (TypeError, ValueError):
        return True, None
    return True, t if t.tzinfo is not None else t.replace(tzinfo=UTC)


@dataclass(slots=True)
class _Episode:
    target: str
    has_start: bool
    start: datetime | None
    end: datetime | None
    outcome: str | None
    action: str | None
    mode: str | None


class EpisodeIndex:
    """Episodes by target, articulated objects and their kitchens; derived answers cached."""

    QUERIES = (
        "SELECT ?e ?object ?start ?end ?outcome ?action ?mode WHERE { "
        f"?e <{AM.actedOn}> ?object . "
        f"OPTIONAL {{ ?e <{AM.startTime}> ?start }} OPTIONAL {{ ?e <{AM.endTime}> ?end }} "
        f"OPTIONAL {{ ?e <{AM.outcome}> ?outcome }} OPTIONAL {{ ?e <{AM.action}> ?action }} "
        f"OPTIONAL {{ ?e <{AM.failureMode}> ?mode }} }}",
        f"SELECT ?o WHERE {{ ?o a <{AM.ArticulatedObject}> }}",
        f"SELECT ?o ?k WHERE {{ ?o <{AM.inKitchen}> ?k }}",
    )

    def __init__(self) -> None:
        self._episodes: dict[str, _Episode] = {}
        self._by_target: dict[str, set[str]] = {}
        self._objects: set[str] = set()
        self._kitchens_of: dict[str, set[str]] = {}
        self._in_kitchen: dict[str, set[str]] = {}
        self._opened: set[str] = set()
        self._failed: dict[str, LastFailure] = {}
        self._cache: dict[tuple[str, str | None], list[str] | list[LastFailure]] = {}

    # building -------------------------------------------------------------------------------
    @classmethod
    def from_rows(
        cls,
        episodes: Iterable[Mapping[str, Mapping[str, str]]],
        objects: Iterable[str],
        kitchens: Iterable[tuple[str, str]],
    ) -> EpisodeIndex:
        """An index from the three ``QUERIES``' solutions (episode rows as SPARQL results
        JSON terms, objects and (object, kitchen) IRIs)."""
        index = cls()
        for row in episodes:
            e = row["e"]["value"]
            if e in index._episodes:  # a second value of some property: the first counts
                continue
            acted = row["object"]
            if acted["type"] != "uri":
                continue
            index._put(
                e,
                acted["value"],
                {
                    k: row[k]["value"]
                    for k in ("start", "end", "outcome", "action", "mode")
                    if k in row
                },
            )
        index._objects.update(objects)
        for o, k in kitchens:
            index._kitchens_of.setdefault(o, set()).add(k)
            index._in_kitchen.setdefault(k, set()).add(o)
        for target in list(index._by_target):
            index._derive(target)
        return index

    def _put(self, e: str, target: str, values: Mapping[str, str]) -> None:
        has_start, start = _time(values.get("start"))
        _, end = _time(values.get("end"))
        ep = _Episode(
            target,
            has_start,
            start,
            end,
            values.get("outcome"),
            values.get("action"),
            values.get("mode"),
        )
        self._episodes[e] = ep
        self._by_target.setdefault(ep.target, set()).add(e)

    def _derive(self, target: str) -> None:
        eps = [(i, self._episodes[i]) for i in self._by_target.get(target, ())]
        if any(ep.outcome == _SUCCEEDED and ep.action in _OPENING for _, ep in eps):
            self._opened.add(target)
        else:
            self._opened.discard(target)
        starts = [ep.start for _, ep in eps if ep.start is not None]
        latest = max(starts) if starts else None
        best: tuple[str, _Episode] | None = None
        for i, ep in eps:
            if ep.outcome != _FAILED or not ep.has_start or ep.end is None:
                continue
            if ep.start is not None and latest is not None and latest > ep.start:
                continue  # a later episode exists
            if best is None or i < best[0]:  # two latest at the same instant: first by IRI
                best = (i, ep)
        if best is None:
            self._failed.pop(target, None)
            return
        i, ep = best
        assert ep.end is not None
        mode = None if ep.mode is None else FAILURE_NAME.get(URIRef(ep.mode))
        self._failed[target] = LastFailure(target, i, mode, ep.end)  # type: ignore[arg-type]

    # the write path -------------------------------------------------------------------------
    def refresh(self, changed: Iterable[Node], triples: Iterable[tuple[Node, Node, Node]]) -> None:
        """Re-read the changed subjects from their triples after a committed write.

        ``triples`` are every (default-graph) triple of the changed subjects now.
        """
        subjects = {str(s) for s in changed if isinstance(s, URIRef)}
        by_subject: dict[str, dict[Node, Node]] = {s: {} for s in subjects}
        types: dict[str, bool] = dict.fromkeys(subjects, False)
        kitchens: dict[str, set[str]] = {s: set() for s in subjects}
        for subj, p, o in triples:
            key = str(subj)
            if key not in by_subject:
                continue
            if p == RDF.type and o == AM.ArticulatedObject:
                types[key] = True
            elif p == AM.inKitchen:
                kitchens[key].add(str(o))
            elif p in _TRACKED:
                by_subject[key].setdefault(p, o)
        affected: set[str] = set()
        for s in subjects:
            old = self._episodes.pop(s, None)
            if old is not None:
                self._by_target.get(old.target, set()).discard(s)
                affected.add(old.target)
            props = by_subject[s]
            acted = props.get(AM.actedOn)
            if isinstance(acted, URIRef):
                names = {
                    "start": AM.startTime,
                    "end": AM.endTime,
                    "outcome": AM.outcome,
                    "action": AM.action,
                    "mode": AM.failureMode,
                }
                self._put(s, str(acted), {k: str(props[p]) for k, p in names.items() if p in props})
                affected.add(str(acted))
            if types[s]:
                self._objects.add(s)
            else:
                self._objects.discard(s)
            for k in self._kitchens_of.pop(s, set()):
                self._in_kitchen.get(k, set()).discard(s)
            for k in kitchens[s]:
                self._kitchens_of.setdefault(s, set()).add(k)
                self._in_kitchen.setdefault(k, set()).add(s)
        for target in affected:
            self._derive(target)
            if not self._by_target.get(target):
                self._by_target.pop(target, None)
        self._cache.clear()

    # answers --------------------------------------------------------------------------------
    def never_opened(self, kitchen: str | None = None) -> list[str]:
        """Objects (by type, or by ``am:inKitchen`` of ``kitchen``) never opened, sorted."""
        key = ("never", kitchen)
        got = self._cache.get(key)
        if got is None:
            pool = self._objects if kitchen is None else self._in_kitchen.get(kitchen, set())
            got = sorted(pool - self._opened)
            self._cache[key] = got
        return list(got)  # type: ignore[arg-type]

    def last_failed(self, kitchen: str | None = None) -> list[LastFailure]:
        """Targets whose latest attempt failed (any target, or objects of ``kitchen``),
        one each (the first latest failed episode by IRI), sorted by target."""
        key = ("failed", kitchen)
        got = self._cache.get(key)
        if got is None:
            if kitchen is None:
                targets: Iterable[str] = self._failed
            else:
                targets = self._in_kitchen.get(kitchen, set()) & self._failed.keys()
            got = [self._failed[t] for t in sorted(targets)]
            self._cache[key] = got
        return list(got)  # type: ignore[arg-type]
