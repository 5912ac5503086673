"""Each package's ``__all__`` is sorted and lists exactly what it exposes."""

from __future__ import annotations

import importlib
import types

import pytest

PACKAGES = ["articulation", "knowledge", "mapping", "robot_iface", "ontologies"]


@pytest.mark.parametrize("name", PACKAGES)
def test_all_is_sorted_and_complete(name: str) -> None:
    module = importlib.import_module(name)
    exported = list(module.__all__)
    assert exported == sorted(exported), f"{name}.__all__ is not sorted"
    public = {
        attr
        for attr, value in vars(module).items()
        if not attr.startswith("_")
        and not isinstance(value, types.ModuleType)
        and getattr(value, "__module__", name).split(".")[0] == name
    }
    assert public <= set(exported), (
        f"{name} exposes names missing from __all__: {public - set(exported)}"
    )
    for attr in exported:
        assert hasattr(module, attr), f"{name}.__all__ lists {attr!r} but it does not exist"


def test_articulation_imports_no_heavy_libraries() -> None:
    import subprocess
    import sys

    code = (
        "import sys, articulation; "
        "bad = [m for m in ('open3d', 'pybullet', 'rdflib', 'zenoh', 'rerun') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stdout + result.stderr
