"""The semantic map: a typed API over an RDF store, SHACL-checked on every write.

Open a map with ``SemanticMap.open(store)`` where ``store`` is a directory (the embedded
Oxigraph store, default ``./artimap-data``), ``"memory:"`` or a remote SPARQL 1.1 endpoint
``"sparql+http://HOST:PORT/query"``. See ``docs/knowledge.md``.
"""

from knowledge._import import ImportReport
from knowledge._import import parse_file as parse_rdf_file
from knowledge._map import SemanticMap
from knowledge._queries import NAMED_QUERIES
from knowledge._records import (
    ACTIONS,
    DOOR_SIDES,
    FAILURE_MODES,
    HANDLE_KINDS,
    MODEL_KINDS,
    MODEL_SOURCES,
    OBJECT_KINDS,
    OUTCOMES,
    Action,
    ArticulatedObjectRecord,
    DoorFeaturesRecord,
    EpisodeRecord,
    FailureMode,
    FitQuality,
    HandleKind,
    HandleRecord,
    KitchenRecord,
    LastFailure,
    ModelKind,
    ModelRecord,
    ModelSource,
    NearestObject,
    ObjectKind,
    Outcome,
    PartRecord,
    PrismaticParameters,
    Record,
    RevoluteParameters,
    RigidParameters,
    model_from_selection,
)
from knowledge._results import QueryLimitError, QueryResult
from knowledge._shacl import ShapeResult
from knowledge._store import DEFAULT_STORE, to_turtle
from knowledge.namespaces import ARTIMAP, DATA, GRAPH, KNOWROB, SOMA

__all__ = [  # noqa: RUF022 (plain sorted(), as tests/test_public_api.py checks)
    "ACTIONS",
    "ARTIMAP",
    "Action",
    "ArticulatedObjectRecord",
    "DATA",
    "DEFAULT_STORE",
    "DOOR_SIDES",
    "DoorFeaturesRecord",
    "EpisodeRecord",
    "FAILURE_MODES",
    "FailureMode",
    "FitQuality",
    "GRAPH",
    "HANDLE_KINDS",
    "HandleKind",
    "HandleRecord",
    "ImportReport",
    "KNOWROB",
    "KitchenRecord",
    "LastFailure",
    "MODEL_KINDS",
    "MODEL_SOURCES",
    "ModelKind",
    "ModelRecord",
    "ModelSource",
    "NAMED_QUERIES",
    "NearestObject",
    "OBJECT_KINDS",
    "OUTCOMES",
    "ObjectKind",
    "Outcome",
    "PartRecord",
    "PrismaticParameters",
    "QueryLimitError",
    "QueryResult",
    "Record",
    "RevoluteParameters",
    "RigidParameters",
    "SOMA",
    "SemanticMap",
    "ShapeResult",
    "model_from_selection",
    "parse_rdf_file",
    "to_turtle",
]
