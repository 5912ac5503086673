"""Every IRI artimap uses, in one place.

``ARTIMAP`` is a closed namespace: a typo such as ``ARTIMAP.Drawr`` raises
``AttributeError`` instead of minting a new IRI. A test checks that every term listed here
is defined in ``ontologies/artimap.ttl``.

Instance data (objects, handles, models, episodes) lives under ``DATA``
(``https://w3id.org/artimap/data/``) unless the caller chooses its own IRIs.
"""

from __future__ import annotations

from rdflib import Namespace, URIRef
from rdflib.namespace import DefinedNamespace

__all__ = ["ARTIMAP", "DATA", "GRAPH", "KNOWROB", "SOMA"]


class ARTIMAP(DefinedNamespace):
    """The artimap ontology, ``https://w3id.org/artimap#`` (prefix ``am:``)."""

    _NS = Namespace("https://w3id.org/artimap#")
    _fail = True

    Action: URIRef
    ArticulatedObject: URIRef
    ArticulationModel: URIRef
    BarHandle: URIRef
    Blocked: URIRef
    CabinetDoor: URIRef
    Cancelled: URIRef
    Clean: URIRef
    Clockwise: URIRef
    Close: URIRef
    ConfigurationRange: URIRef
    ContactLost: URIRef
    CounterClockwise: URIRef
    Dishwasher: URIRef
    DoorFeatures: URIRef
    Drawer: URIRef
    Episode: URIRef
    Explore: URIRef
    Failed: URIRef
    FailureMode: URIRef
    GraspFailed: URIRef
    Handle: URIRef
    HandleNotFound: URIRef
    HingeSide: URIRef
    IKFailure: URIRef
    Importer: URIRef
    Kitchen: URIRef
    KnobHandle: URIRef
    Learned: URIRef
    LeftHinge: URIRef
    LegacyResource: URIRef
    LeverDirection: URIRef
    LeverHandle: URIRef
    Locked: URIRef
    MapImport: URIRef
    MapWrite: URIRef
    ModelSource: URIRef
    NotPushable: URIRef
    Open: URIRef
    OpeningSide: URIRef
    Outcome: URIRef
    Oven: URIRef
    Point: URIRef
    Pose: URIRef
    Prior: URIRef
    PrismaticModel: URIRef
    PullSide: URIRef
    PushSide: URIRef
    ReconstructedPart: URIRef
    Refrigerator: URIRef
    RevoluteModel: URIRef
    RightHinge: URIRef
    RigidModel: URIRef
    Robot: URIRef
    RobotFault: URIRef
    RoomDoor: URIRef
    SlippedAtStart: URIRef
    SlippedDuringMotion: URIRef
    Succeeded: URIRef
    Taught: URIRef
    Teach: URIRef
    Timeout: URIRef
    TooHeavyAtStart: URIRef
    TooHeavyDuringMotion: URIRef
    Traverse: URIRef
    Vector: URIRef
    WorkspaceLimit: URIRef
    actedOn: URIRef
    action: URIRef
    axisDirection: URIRef
    axisPoint: URIRef
    bboxMax: URIRef
    bboxMin: URIRef
    centreHeight: URIRef
    checksum: URIRef
    configurationMax: URIRef
    configurationMin: URIRef
    configurationReached: URIRef
    depth: URIRef
    direction: URIRef
    doorFactsSeenAt: URIRef
    doorHeight: URIRef
    doorOpening: URIRef
    doorOpeningSeenAt: URIRef
    doorWidth: URIRef
    doorwayWidth: URIRef
    endTime: URIRef
    failureMode: URIRef
    file: URIRef
    frame: URIRef
    graspOrientation: URIRef
    graspRotationOffset: URIRef
    handleLength: URIRef
    handleOffsetY: URIRef
    handleOffsetZ: URIRef
    hiddenSide: URIRef
    hasConfigurationRange: URIRef
    hasDoorFeatures: URIRef
    hasHandle: URIRef
    hasModel: URIRef
    hasPart: URIRef
    hasPose: URIRef
    height: URIRef
    hingeSide: URIRef
    inKitchen: URIRef
    inlierRatio: URIRef
    label: URIRef
    leverDirection: URIRef
    lockedSeen: URIRef
    meshChecksum: URIRef
    meshFile: URIRef
    modelOf: URIRef
    modelSource: URIRef
    note: URIRef
    numberOfPoses: URIRef
    openingSide: URIRef
    origin: URIRef
    outcome: URIRef
    partConfiguration: URIRef
    partFramePose: URIRef
    partModel: URIRef
    pointCount: URIRef
    posterior: URIRef
    qw: URIRef
    qx: URIRef
    qy: URIRef
    qz: URIRef
    radius: URIRef
    referenceDirection: URIRef
    rigidPose: URIRef
    robot: URIRef
    robotId: URIRef
    sourceGraph: URIRef
    specular: URIRef
    startTime: URIRef
    usedModel: URIRef
    wallLength: URIRef
    wallThickness: URIRef
    width: URIRef
    x: URIRef
    y: URIRef
    z: URIRef


#: KnowRob 1 (``knowrob:``), for importing KnowRob semantic maps.
KNOWROB = Namespace("http://knowrob.org/kb/knowrob.owl#")
#: SOMA (``soma:``), the socio-physical model of activities (KnowRob 2).
SOMA = Namespace("http://www.ease-crc.org/ont/SOMA.owl#")
#: Default base of instance IRIs minted by ``SemanticMap``.
DATA = Namespace("https://w3id.org/artimap/data/")
#: Names of the named graphs artimap keeps beside the map's default graph.
GRAPH = Namespace("https://w3id.org/artimap/graph/")
