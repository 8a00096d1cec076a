"""The tree's one hard boundary (docs/style.md#boundaries): the autopilot knows the vehicle
only through its own configuration and MAVLink, never the simulator's code or truth; the
ground-control tools are clients and never see the simulator (they share the autopilot's
mission-item and track-file definitions, so a file a client accepts is one the vehicle
accepts); nothing shipped depends on the rehearsal tools or the tests. The data-file reader
(datafile/) is shared by both sides, so it depends on nothing but the standard library.

And the test groups (tests/conftest.py): every test that starts a process is marked
`process`, so `pytest -m "not process"` stays in-process and fast.
"""

from __future__ import annotations

import ast
import functools
import sys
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
    ("datafile", {"sitl", "autopilot", "rehearsal", "gcs_scripts", "links", "tests"}),
    # the Zenoh edge and the Rerun sink: shared by both programs, they know neither
    ("telemetry", {"sitl", "autopilot", "rehearsal", "gcs_scripts", "viewer", "tests"}),
    ("viewer", {"sitl", "autopilot", "rehearsal", "gcs_scripts", "tests"}),
])
def test_package_does_not_import_across_the_boundary(package, forbidden):
    files = sorted((REPO / package).rglob("*.py"))
    assert files
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & forbidden) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


#: The autopilot's layers below the MAVLink edge: they talk in typed messages and events.
PURE_AUTOPILOT = ("core", "control", "planning", "navigation", "vehicle")
WIRE = {"pymavlink", "socket", "select", "selectors", "asyncio", "mavsdk",
        "zenoh", "rerun", "telemetry", "viewer"}  # telemetry is published at the edge


@pytest.mark.parametrize("layer", PURE_AUTOPILOT)
def test_autopilot_layers_below_the_mavlink_edge_import_no_wire_or_socket(layer):
    files = sorted((REPO / "autopilot" / layer).rglob("*.py"))
    assert files
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & WIRE) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.process  # a fresh interpreter, so nothing imported before counts
def test_importing_the_vehicle_and_its_layers_does_not_load_pymavlink():
    """Not even indirectly: the offline runner flies the vehicle without any wire code."""
    import subprocess
    import sys

    mods = [".".join(f.relative_to(REPO).with_suffix("").parts) for layer in PURE_AUTOPILOT
            for f in sorted((REPO / "autopilot" / layer).rglob("*.py"))
            if f.stem != "__init__"]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "print(sorted(m for m in sys.modules if m.split('.')[0] in "
              "('pymavlink', 'sitl', 'rehearsal', 'gcs_scripts')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, check=True)
    assert out.stdout.strip() == "[]"


def _autopilot_targets(path: Path) -> set[str]:
    """The autopilot sub-packages (or top modules) a file imports, relative imports and
    `from autopilot import x` included."""
    parts = path.relative_to(REPO).with_suffix("").parts  # ("autopilot", layer, ...)
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                base = list(parts[:-1])[: len(parts) - node.level]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            names = [module] if module != "autopilot" else [
                f"autopilot.{a.name}" for a in node.names]
        else:
            continue
        out |= {n.split(".")[1] for n in names
                if n.startswith("autopilot.") and len(n.split(".")) > 1}
    return out


#: core <- control, planning, navigation <- vehicle <- mavlink <- sim_client <- the
#: SIM_* relay and the telemetry edge <- the process loop <- the CLI.
LAYER_RANK = {"core": 0, "control": 1, "planning": 2, "navigation": 2, "vehicle": 3,
              "mavlink": 4, "sim_client": 5, "sim_params": 6, "telemetry_out": 6,
              "runner": 7, "cli": 8}


def test_the_layers_import_one_way():
    """Every import inside the autopilot goes down the ranks (or stays level); a module
    the ranks do not know is itself an error, so a new one must be placed."""
    bad = []
    for f in sorted((REPO / "autopilot").rglob("*.py")):
        rel = f.relative_to(REPO / "autopilot").with_suffix("").parts
        if rel == ("__init__",):
            continue
        own = rel[0]
        if own not in LAYER_RANK:
            bad.append(f"{f.relative_to(REPO)}: not in LAYER_RANK")
            continue
        for target in _autopilot_targets(f) - {own}:
            if target not in LAYER_RANK:
                bad.append(f"{f.relative_to(REPO)} imports autopilot.{target}: unknown")
            elif LAYER_RANK[target] > LAYER_RANK[own]:
                bad.append(f"{f.relative_to(REPO)} imports autopilot.{target} (up)")
    assert bad == []


def test_the_one_way_check_sees_every_form_of_import(tmp_path, monkeypatch):
    """The checker itself: plain, relative and `from autopilot import` forms count."""
    pkg = tmp_path / "autopilot" / "core"
    pkg.mkdir(parents=True)
    probe = pkg / "probe.py"
    probe.write_text("import autopilot.vehicle.modes\nfrom .. import mavlink\n"
                     "from autopilot import cli\nfrom ..control import pid\n")
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert _autopilot_targets(probe) == {"vehicle", "mavlink", "cli", "control"}


def test_the_offline_runner_builds_no_controller_of_its_own():
    """It drives autopilot.vehicle.Vehicle, so the offline and MAVLink paths cannot drift."""
    names = set()
    for node in ast.walk(ast.parse((REPO / "rehearsal" / "offline.py").read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names |= {a.name for a in node.names}
    assert "Vehicle" in names
    assert not names & {"TrackingController", "EscMonitor", "ControllerConfig"}


def test_the_contracts_import_no_bus():
    """links/ is data both ends import (the key space included): no Zenoh, no Rerun."""
    files = sorted((REPO / "links").rglob("*.py"))
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) & {"zenoh", "rerun"})
           for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def test_the_contracts_import_only_the_standard_library_and_the_data_reader():
    """links/ is imported by both ends: it may not pull either side in."""
    files = sorted((REPO / "links").rglob("*.py"))
    assert files
    allowed = set(sys.stdlib_module_names) | {"links", "datafile", "__future__"}
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) - allowed) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


def test_datafile_uses_only_the_standard_library():
    """No numpy, no pymavlink: the simulator and the autopilot both import it."""
    files = sorted((REPO / "datafile").rglob("*.py"))
    assert files
    allowed = set(sys.stdlib_module_names) | {"datafile", "__future__"}
    bad = {str(f.relative_to(REPO)): sorted(_imported_packages(f) - allowed) for f in files}
    assert {k: v for k, v in bad.items() if v} == {}


# --- test groups ---------------------------------------------------------------------------
TESTS = REPO / "tests"
# names whose use starts a process or a third-party client; anything in tests/ reaching one
# of them (through its own functions, fixtures, tests/ helpers or conftest fixtures) does
PROCESS_NAMES = frozenset({"subprocess", "Popen", "ProcessGroup", "ManagedProcess", "mavsdk",
                           "MAVProxy", "mavproxy", "start_stack", "rehearse"})


def _refs(node: ast.AST) -> set[str]:
    """Every name a definition mentions: names, attributes, arguments, imports."""
    out: set[str] = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
        elif isinstance(n, ast.arg):
            out.add(n.arg)
        elif isinstance(n, ast.Import):
            out.update(a.name.split(".")[0] for a in n.names)
        elif isinstance(n, ast.ImportFrom):
            out.update(a.asname or a.name for a in n.names)
            if n.module:
                out.add(n.module.split(".")[0])
    return out


def _definitions(module: Path) -> tuple[list[tuple[str, Path, str]], dict[str, set[str]]]:
    """(names imported from other tests/ modules as (alias, module, name), and each
    top-level definition's references)."""
    tree = ast.parse(module.read_text(encoding="utf-8"), str(module))
    imports = [(a.asname or a.name, REPO / (n.module.replace(".", "/") + ".py"), a.name)
               for n in ast.walk(tree)
               if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("tests.")
               for a in n.names]
    refs = {n.name: _refs(n) for n in tree.body
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)}
    return imports, refs


@functools.cache
def _reaching_all() -> dict[Path, frozenset[str]]:
    """For each tests/ module, its top-level names (definitions, names imported from
    other tests/ modules, conftest fixtures) that reach PROCESS_NAMES: one fixpoint over
    all modules, since they import each other."""
    modules = sorted(TESTS.glob("*.py"))
    conftest = TESTS / "conftest.py"
    parsed = {m: _definitions(m) for m in modules}
    reach: dict[Path, set[str]] = {m: set() for m in modules}
    changed = True
    while changed:
        changed = False
        for m in modules:
            imports, refs = parsed[m]
            new = set(reach[m])
            new.update(alias for alias, helper, name in imports
                       if name in reach.get(helper, ()))
            if m != conftest:
                new |= reach[conftest]  # its fixtures, requested by name
            new.update(name for name, used in refs.items() if used & (PROCESS_NAMES | new))
            if new != reach[m]:
                reach[m] = new
                changed = True
    return {m: frozenset(r) for m, r in reach.items()}


def _reaching(module: Path) -> frozenset[str]:
    return _reaching_all()[module]


def _is_process_mark(node: ast.AST) -> bool:
    """`pytest.mark.process` (or a list/tuple holding it)."""
    if isinstance(node, ast.List | ast.Tuple):
        return any(_is_process_mark(e) for e in node.elts)
    return (isinstance(node, ast.Attribute) and node.attr == "process"
            and isinstance(node.value, ast.Attribute) and node.value.attr == "mark")


def _unmarked_process_tests(module: Path) -> list[str]:
    tree = ast.parse(module.read_text(encoding="utf-8"), str(module))
    module_marked = any(
        isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "pytestmark" for t in n.targets)
        and _is_process_mark(n.value) for n in tree.body)
    reach = _reaching(module)
    return [n.name for n in tree.body
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
            and n.name.startswith("test_") and n.name in reach and not module_marked
            and not any(_is_process_mark(d) for d in n.decorator_list)]


def test_every_test_that_starts_a_process_is_marked_process():
    """Static half of the guard (tests/conftest.py refuses the start at run time)."""
    modules = sorted(TESTS.glob("test_*.py"))
    unmarked = {m.name: _unmarked_process_tests(m) for m in modules}
    assert {k: v for k, v in unmarked.items() if v} == {}


def test_the_process_check_sees_through_fixtures_and_helpers():
    """The check must not pass by finding nothing: conftest fixtures, tests/ helper
    classes and in-module helpers all count."""
    assert {"vehicle_stub", "ftp_stub", "protocol_vehicle"} <= _reaching(TESTS / "conftest.py")
    assert {"SitlProcess", "lockstep_runs"} <= _reaching(TESTS / "test_sitl_process.py")
    assert "gcs" in _reaching(TESTS / "test_mission_protocol.py")
    assert "test_table_has_required_params_with_16_char_ids_sorted_by_name" not in (
        _reaching(TESTS / "test_params.py"))
