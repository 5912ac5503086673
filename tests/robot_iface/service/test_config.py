from __future__ import annotations

from pathlib import Path

import pytest

from articulation.errors import InvalidInputError
from robot_iface.service import Credential, Limits, ServiceConfig, load_config
from tests.robot_iface.service.helpers import READ_TOKEN, TOKEN, write_config


def test_default_config_grants_nothing() -> None:
    cfg = load_config(None)
    assert cfg.credentials == ()
    assert cfg.authorise(TOKEN, "update") is None
    assert cfg.authorise("", "task") is None
    assert cfg.prefix == "artimap"


def test_config_file_round_trip(tmp_path: Path) -> None:
    cfg = load_config(write_config(tmp_path / "serve.toml", extra='[zenoh]\nprefix = "site/a"\n'))
    assert cfg.limits.max_results == 500
    assert cfg.prefix == "site/a"
    planner = cfg.authorise(TOKEN, "update")
    assert planner is not None and planner.name == "planner"
    assert cfg.authorise(TOKEN, "task") is not None
    assert cfg.authorise(READ_TOKEN, "update") is None
    assert cfg.authorise(TOKEN + "x", "update") is None


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[limits]\nquery_timeout_s = -1\n", "query_timeout_s"),
        ("[limits]\nbogus = 1\n", "unknown [limits]"),
        ("[other]\n", "unknown sections"),
        ('[[credentials]]\nname = "a"\ntoken = "short"\n', "at least 8"),
        ('[[credentials]]\nname = "a"\ntoken = "long-enough"\nscopes = ["admin"]\n', "scopes"),
        ('[zenoh]\nprefix = "a/*"\n', "wildcards"),
        ("not toml [", "not valid TOML"),
    ],
)
def test_bad_config_is_a_clear_error(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InvalidInputError, match=fragment.replace("[", r"\[")):
        load_config(path)


def test_values_validate() -> None:
    with pytest.raises(InvalidInputError):
        Limits(max_results=0)
    with pytest.raises(InvalidInputError, match="unique"):
        ServiceConfig(
            credentials=(
                Credential("a", "12345678", frozenset()),
                Credential("a", "87654321", frozenset()),
            )
        )
