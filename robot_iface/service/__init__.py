"""artimap as a service: SPARQL 1.1 over HTTP and zenoh, robot tasks, configuration.

See ``docs/interfaces.md``. ``Service`` is what ``artimap serve`` runs; ``ZenohClient`` talks
to it; ``SparqlHttpServer`` and ``ZenohService`` are its two faces over one ``SparqlEngine``.
"""

from robot_iface.service._client import ZenohClient
from robot_iface.service._config import SCOPES, Credential, Limits, ServiceConfig, load_config
from robot_iface.service._events import classify_changes, watch_map
from robot_iface.service._guard import FAULT_FAILURE_MODE, RobotFault, TaskCancelled, TaskRobot
from robot_iface.service._http import SparqlHttpServer, parse_host_port
from robot_iface.service._priority import CONTROL_PRIORITY, ControlPriority
from robot_iface.service._results import QueryAnswer
from robot_iface.service._serve import (
    SERVICE_FILE,
    LockedRobot,
    RobotThread,
    ServeOptions,
    Service,
    find_service,
    robot_state,
)
from robot_iface.service._sim import resolve_object
from robot_iface.service._sparql import Reply, ServiceError, SparqlEngine
from robot_iface.service._tasks import (
    TASK_ACTIONS,
    TaskContext,
    TaskExecutor,
    TaskOutcome,
    TaskQueue,
    TaskRequest,
    TaskStatus,
    parse_task_request,
)
from robot_iface.service._zenoh import ZenohService, bearer, zenoh_config

__all__ = [  # noqa: RUF022 (plain sorted(), like the other packages)
    "CONTROL_PRIORITY",
    "ControlPriority",
    "Credential",
    "FAULT_FAILURE_MODE",
    "Limits",
    "LockedRobot",
    "QueryAnswer",
    "Reply",
    "RobotFault",
    "RobotThread",
    "SCOPES",
    "SERVICE_FILE",
    "ServeOptions",
    "Service",
    "ServiceConfig",
    "ServiceError",
    "SparqlEngine",
    "SparqlHttpServer",
    "TASK_ACTIONS",
    "TaskCancelled",
    "TaskContext",
    "TaskExecutor",
    "TaskOutcome",
    "TaskQueue",
    "TaskRequest",
    "TaskRobot",
    "TaskStatus",
    "ZenohClient",
    "ZenohService",
    "bearer",
    "classify_changes",
    "find_service",
    "load_config",
    "parse_host_port",
    "parse_task_request",
    "resolve_object",
    "robot_state",
    "watch_map",
    "zenoh_config",
]
