"""artimap as a service: the SPARQL 1.1 HTTP endpoint, the zenoh service, its configuration."""

from robot_iface.service._config import SCOPES, Credential, Limits, ServiceConfig, load_config
from robot_iface.service._http import SparqlHttpServer, parse_host_port
from robot_iface.service._results import QueryAnswer
from robot_iface.service._sparql import Reply, ServiceError, SparqlEngine

__all__ = [
    "SCOPES",
    "Credential",
    "Limits",
    "QueryAnswer",
    "Reply",
    "ServiceConfig",
    "ServiceError",
    "SparqlEngine",
    "SparqlHttpServer",
    "load_config",
    "parse_host_port",
]
