"""Shared parts of the fuzz tests: hypothesis settings, map fingerprints, mutations."""

from __future__ import annotations

import hashlib
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from knowledge import SemanticMap

#: Seeded (derandomized), no example database, no deadline (the machine is shared).
FUZZ = settings(
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: Error codes a refused request may carry; ``store_error`` and ``internal`` are bugs here.
ERROR_CODES = frozenset(
    {
        "malformed_query",
        "update_not_allowed",
        "bad_request",
        "invalid_json",
        "unknown_action",
        "unknown_object",
        "unknown_task",
        "unauthorised",
        "forbidden",
        "not_acceptable",
        "unsupported_media_type",
        "shape_violation",
        "too_many_results",
        "timeout",
        "busy",
        "method_not_allowed",  # HTTP 405 (GET /update); not in docs/interfaces.md's table
        "not_found",
    }
)

#: SPARQL injection payloads (in IRIs, strings, robot ids).
INJECTIONS = [
    "x> } ; DROP ALL ; INSERT DATA { <urn:a> <urn:b> <urn:c> } #",
    'x" } ; CLEAR DEFAULT ; #',
    "https://w3id.org/artimap/data/object/drawer0> ?p ?o } ; DELETE WHERE { ?s ?p ?o } #",
    "https://w3id.org/artimap/data/object/drawer0>\n} DROP ALL",
    "urn:x\\u003e } DROP ALL { <urn:y",
    '\\" } ; DROP ALL ; #',
    "'''} ; DROP ALL ; '''",
    "urn:x}{<>",
    "urn:x\x00DROP",
    "urn:x` DROP ALL",
    "urn:x%3E%20%7D%20DROP%20ALL",
]


def fuzz(n: int) -> settings:
    """``FUZZ`` with ``n`` examples."""
    return settings(FUZZ, max_examples=n)


def fingerprint(smap: SemanticMap) -> str:
    """A hash of every quad of the map (order-free)."""
    rows = sorted(repr(q) for q in smap._backend.quads())
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()


def json_values() -> st.SearchStrategy[Any]:
    scalars = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=40)
    return st.recursive(
        scalars,
        lambda inner: (
            st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
        ),
        max_leaves=12,
    )


@st.composite
def mutated(draw: st.DrawFn, text: str) -> str:
    """``text`` with a few random character deletions, insertions and replacements."""
    chars = list(text)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["del", "ins", "rep", "cut"]))
        i = draw(st.integers(0, max(0, len(chars) - 1)))
        c = draw(st.sampled_from([*list("{}<>\"';.?:#\\ \n()*,"), "a", "0", "\x00", "é"]))
        if op == "del" and chars:
            del chars[i]
        elif op == "ins":
            chars.insert(i, c)
        elif op == "rep" and chars:
            chars[i] = c
        elif op == "cut":
            chars = chars[:i]
    return "".join(chars)
