"""A read-only open of a store another process is compacting is retried, then refused clearly."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

import knowledge._store as store_mod
from articulation.errors import StoreError


def _fake_ox(fail_times: int) -> tuple[SimpleNamespace, list[str]]:
    calls: list[str] = []

    def read_only(path: str) -> str:
        calls.append(path)
        if len(calls) <= fail_times:
            raise RuntimeError("Corruption: IO error: No such file or directory: 000123.sst")
        return "store"

    return SimpleNamespace(Store=SimpleNamespace(read_only=read_only)), calls


def test_a_compaction_race_is_retried(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    fake, calls = _fake_ox(fail_times=2)
    monkeypatch.setattr(store_mod, "ox", fake)
    monkeypatch.setattr(store_mod, "READ_ONLY_PAUSE_S", 0.0)
    assert store_mod._open_read_only(tmp_path) == "store"
    assert len(calls) == 3


def test_a_store_that_keeps_changing_is_a_store_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    fake, calls = _fake_ox(fail_times=99)
    monkeypatch.setattr(store_mod, "ox", fake)
    monkeypatch.setattr(store_mod, "READ_ONLY_PAUSE_S", 0.0)
    with pytest.raises(StoreError, match=r"read-only: it changed under the open 5 times"):
        store_mod._open_read_only(tmp_path)
    assert len(calls) == store_mod.READ_ONLY_ATTEMPTS
