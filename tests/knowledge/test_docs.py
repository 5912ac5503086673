"""The API example at the top of docs/knowledge.md runs as written (on an in-memory map)."""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "knowledge.md"


def test_api_overview_example_runs(tmp_path: Path) -> None:
    text = DOC.read_text(encoding="utf-8")
    block = re.search(r"```python\n(.*?)```", text, re.S)
    assert block is not None
    code = block.group(1).replace('"./artimap-data"', '"memory:"')
    code = code.replace('smap.query("SELECT ...", bindings={...})', "smap.query('ASK {}')")
    code = code.replace(
        'smap.sparql_update("INSERT DATA {...}")', "smap.sparql_update('INSERT DATA {}')"
    )
    code = code.replace('smap.query_limited("SELECT ...",', "smap.query_limited('ASK {}',")
    code = code.replace('smap.import_file("kitchen.owl")', "None")
    code = code.replace('smap.export("map.ttl")', f"smap.export({str(tmp_path / 'map.ttl')!r})")
    exec(compile(code, str(DOC), "exec"), {})
    assert (tmp_path / "map.ttl").stat().st_size > 0
