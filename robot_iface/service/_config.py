"""Service configuration: credentials, access rules and limits, read from a TOML file.

The defaults are safe: with no configuration file the SPARQL endpoints are read-only and
robot tasks are refused, because no credential exists that could authorise them.

Example (``serve.toml``)::

    [limits]
    query_timeout_s = 5.0      # a query running longer is answered with a timeout error
    max_results = 10000        # solutions (or triples) per answer; more is an error
    max_concurrent_queries = 4 # queries evaluated at once; further ones wait or get "busy"

    [zenoh]
    prefix = "artimap"         # key prefix of every key expression the service declares
    config_file = "zenoh-acl.json5"  # optional zenoh configuration (authentication, ACL, TLS)
    trust_acl = false          # true: zenoh's ACL alone authorises updates and tasks

    [[credentials]]
    name = "planner"
    token = "s3cret-planner-token"
    scopes = ["update", "task"]   # "update": SPARQL Update; "task": robot tasks
"""

from __future__ import annotations

import hmac
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from articulation.errors import InvalidInputError

__all__ = ["SCOPES", "Credential", "Limits", "ServiceConfig", "load_config"]

#: What a credential may allow.
SCOPES = frozenset({"update", "task"})


@dataclass(frozen=True, slots=True, eq=False)
class Credential:
    """A named bearer token and the scopes it grants (``"update"``, ``"task"``)."""

    name: str
    token: str
    scopes: frozenset[str]

    def __post_init__(self) -> None:
        if not self.name:
            raise InvalidInputError("a credential needs a non-empty name")
        if len(self.token) < 8:
            raise InvalidInputError(
                f"the token of credential {self.name!r} must have at least 8 characters "
                f"(got {len(self.token)})"
            )
        unknown = set(self.scopes) - SCOPES
        if unknown:
            raise InvalidInputError(
                f"credential {self.name!r}: scopes must be among {sorted(SCOPES)} "
                f"(got {sorted(unknown)})"
            )


@dataclass(frozen=True, slots=True, eq=False)
class Limits:
    """Bounds that keep a heavy query from starving the service or the robot.

    Attributes
    ----------
    query_timeout_s : seconds a query may run before it is answered with a timeout error.
    max_results : solutions or triples one answer may hold; a larger result is an error.
    max_concurrent_queries : queries evaluated at the same time.
    max_request_bytes : largest accepted request body (query or update text), bytes.
    """

    query_timeout_s: float = 5.0
    max_results: int = 10_000
    max_concurrent_queries: int = 4
    max_request_bytes: int = 1_000_000

    def __post_init__(self) -> None:
        if not self.query_timeout_s > 0:
            raise InvalidInputError(f"query_timeout_s must be > 0 (got {self.query_timeout_s})")
        for name in ("max_results", "max_concurrent_queries", "max_request_bytes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InvalidInputError(f"{name} must be an integer >= 1 (got {value!r})")


@dataclass(frozen=True, slots=True, eq=False)
class ServiceConfig:
    """Everything ``artimap serve`` reads from ``--config``; the defaults are read-only."""

    credentials: tuple[Credential, ...] = ()
    limits: Limits = field(default_factory=Limits)
    prefix: str = "artimap"
    zenoh_config_file: Path | None = None
    trust_acl: bool = False

    def __post_init__(self) -> None:
        bad = set('*$#?" ')
        if not self.prefix or self.prefix.startswith("/") or self.prefix.endswith("/"):
            raise InvalidInputError(
                f"the key prefix must be a non-empty key expression without leading or "
                f"trailing '/' (got {self.prefix!r})"
            )
        if any(c in bad for c in self.prefix):
            raise InvalidInputError(
                f"the key prefix must not contain wildcards or {sorted(bad)} (got {self.prefix!r})"
            )
        if self.trust_acl and self.zenoh_config_file is None:
            raise InvalidInputError(
                "zenoh.trust_acl = true needs zenoh.config_file: a zenoh config with "
                "authentication and an access-control list that guards the update and task keys"
            )
        names = [c.name for c in self.credentials]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"credential names must be unique (got {names})")

    def authorise(self, token: str | None, scope: str) -> Credential | None:
        """The credential holding ``token`` if it grants ``scope``; ``None`` otherwise.

        Tokens are compared in constant time.
        """
        if not token:
            return None
        found = None
        for cred in self.credentials:
            if hmac.compare_digest(cred.token.encode(), token.encode()) and scope in cred.scopes:
                found = cred
        return found


def _table(data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InvalidInputError(f"[{key}] must be a table (got {type(value).__name__})")
    return value


def load_config(path: Path | None) -> ServiceConfig:
    """Read a service configuration file (TOML); ``None`` gives the safe default.

    Raises
    ------
    InvalidInputError
        The file is not valid TOML or holds unknown keys or wrong types.
    OSError
        The file cannot be read.
    """
    if path is None:
        return ServiceConfig()
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"service config {path} is not valid TOML: {exc}") from exc
    unknown = set(data) - {"limits", "zenoh", "credentials"}
    if unknown:
        raise InvalidInputError(
            f"service config {path}: unknown sections {sorted(unknown)} "
            "(allowed: limits, zenoh, credentials)"
        )
    lim = _table(data, "limits")
    allowed_limits = set(Limits.__dataclass_fields__)
    if set(lim) - allowed_limits:
        raise InvalidInputError(
            f"service config {path}: unknown [limits] keys {sorted(set(lim) - allowed_limits)}"
        )
    try:
        limits = Limits(**lim)
    except TypeError as exc:
        raise InvalidInputError(f"service config {path}: [limits]: {exc}") from exc
    zen = _table(data, "zenoh")
    zen_keys = {"prefix", "config_file", "trust_acl"}
    if set(zen) - zen_keys:
        raise InvalidInputError(
            f"service config {path}: unknown [zenoh] keys {sorted(set(zen) - zen_keys)}"
        )
    trust = zen.get("trust_acl", False)
    if not isinstance(trust, bool):
        raise InvalidInputError(f"service config {path}: zenoh.trust_acl must be true or false")
    prefix = zen.get("prefix", "artimap")
    if not isinstance(prefix, str):
        raise InvalidInputError(f"service config {path}: zenoh.prefix must be a string")
    zcfg = zen.get("config_file")
    zenoh_file = None
    if zcfg is not None:
        if not isinstance(zcfg, str):
            raise InvalidInputError(f"service config {path}: zenoh.config_file must be a string")
        zenoh_file = (Path(path).parent / zcfg).resolve()
    raw_creds = data.get("credentials", [])
    if not isinstance(raw_creds, list):
        raise InvalidInputError(f"service config {path}: credentials must be an array of tables")
    creds = []
    for i, c in enumerate(raw_creds):
        if not isinstance(c, dict) or set(c) - {"name", "token", "scopes"}:
            raise InvalidInputError(
                f"service config {path}: credentials[{i}] must be a table with name, token, scopes"
            )
        name, token, scopes = c.get("name"), c.get("token"), c.get("scopes", [])
        if (
            not isinstance(name, str)
            or not isinstance(token, str)
            or not isinstance(scopes, list)
            or not all(isinstance(s, str) for s in scopes)
        ):
            raise InvalidInputError(
                f"service config {path}: credentials[{i}] needs name (string), token (string) "
                "and scopes (array of strings)"
            )
        creds.append(Credential(name, token, frozenset(scopes)))
    return ServiceConfig(
        credentials=tuple(creds),
        limits=limits,
        prefix=prefix,
        zenoh_config_file=zenoh_file,
        trust_acl=trust,
    )
