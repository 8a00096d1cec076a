"""The tree's one hard boundary (system.md): the autopilot knows the vehicle only through
its own configuration and MAVLink, never the simulator's code or truth; the ground-control
tools are clients and never see the simulator (they share the autopilot's mission-item and
track-file definitions, so a file a client accepts is one the vehicle accepts); nothing
shipped depends on the rehearsal tools or the tests."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _imported_packages(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize(("package", "forbidden"), [
    ("autopilot", {"sitl", "rehearsal", "gcs_scripts", "tests"}),
    ("gcs_scripts", {"sitl", "rehearsal", "tests"}),
    ("sitl", {"autopilot", "rehearsal", "gcs_scripts", "tests"}),
])
def test_package_does_not_import_across_the_boundary(package, forbidden):
    files = sorted((REPO / package).rglob("*.py"))
    assert files
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & forbidden) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}
