"""The package's shape, read from its source with ``ast`` (DESIGN.md "Layers"), and the static
rules over ``fleetctl/``, ``bench/`` and ``tests/``: no import cycle, no module over 300 lines unless its
docstring says why (a line starting "Over 300 lines:"), no function over 60 lines, none with more
than 6 positional parameters (``self``/``cls`` not counted).

Every import counts, the ones inside functions and under ``TYPE_CHECKING`` included: a cycle a
lazy import hides is still a cycle in the design. What breaks a rule today is listed below, by
name, in allow-lists that the tests also hold to: an entry that no longer breaks its rule fails,
so that each list only shrinks.

Over 300 lines: one reading of the source (the import graph, the sizes) serves every rule.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "fleetctl"
BENCH = ROOT.parent / "bench"
TESTS = ROOT.parent / "tests"
MAX_LINES = 300
MAX_FUNCTION_LINES = 60
MAX_POSITIONAL = 6
SIZE_REASON = "Over 300 lines:"

# Data flows down: a module may import its own package and anything of a lower rank.
RANKS = {
    "vehicle": 0,
    "config": 0,
    "flightlog": 0,
    "geo": 0,
    "clock": 0,
    "formation_geometry": -1,  # under the bottom floor (numpy only): the formation at rest, for config/ and control/
    "link_quality": -1,  # numpy only: what a link carried, for vehicle.py's status and every backend
    "telemetry_rates": 0.5,  # the rates fleetctl asks PX4 for (from the fleet file): for drivers/ and preflight/
    "control": 1,
    "estimation": 1,
    "sensors": 1,
    "sim": 2,  # the World; sim/emulate/ speaks the sensors' wire formats
    "drivers": 3,  # drivers/sim.py may use the World
    "sitl": 3,  # real PX4 SITL for rehearsal, beside sim/emulate: may use sim/ and sensors/, not drivers/ or flight/
    "analysis": 4,
    "preflight": 4,
    "monitor": 4,
    "px4logs": 4,  # PX4's own logs: where they go, pulling them through drivers/mavsdk/logs.py
    "flight": 5,  # runs preflight before arming, and shows analysis's summary
    "sweep": 5.5,  # many simulated flights (flight/run.py) and their table; --set for commands/fly.py too
    "commands": 6,  # the command line's face, one module per command, over flight and the rest
    "cli": 7,  # assembles commands/ into the app
    "__main__": 8,
    "__init__": 0,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(root: Path) -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(root.rglob("*.py"))}


MODULES = _modules(ROOT)
BENCH_MODULES = _modules(BENCH)
TEST_MODULES = _modules(TESTS)
ALL_MODULES = {**MODULES, **BENCH_MODULES, **TEST_MODULES}


def _imports(name: str, path: Path) -> set[str]:
    """The fleetctl modules (and third-party top-level packages) ``name`` imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            for alias in node.names:  # ``from fleetctl.sim import world`` imports the module sim.world
                if f"{target}.{alias.name}" in ALL_MODULES:
                    found.add(f"{target}.{alias.name}")
    return found


GRAPH = {name: _imports(name, path) for name, path in ALL_MODULES.items()}
PACKAGES = {"fleetctl", "bench", "tests"}


def _internal(name: str) -> set[str]:
    """The modules of fleetctl/, bench/ and tests/ that ``name`` imports (bench's may import fleetctl's)."""
    return {m for m in GRAPH[name] if m in ALL_MODULES and m not in PACKAGES and m != name}


def _top(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


# Import cycles let through, as the edges that close them (none: a cycle is a design fault)
CYCLE_EDGES_ALLOWED: set[tuple[str, str]] = set()


def _first_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``edges`` (module -> the modules it imports), or None."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(edges[node]):
            if state.get(dep) == 1:
                return stack[stack.index(dep) :] + [dep]
            if dep not in state and (cycle := visit(dep)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for module in sorted(edges):
        if module not in state and (cycle := visit(module)):
            return cycle
    return None


def _reaches(edges: dict[str, set[str]], start: str, goal: str) -> bool:
    seen, todo = set(), [start]
    while todo:
        node = todo.pop()
        if node == goal:
            return True
        if node not in seen:
            seen.add(node)
            todo.extend(edges[node])
    return False


EDGES = {name: _internal(name) for name in GRAPH}


def test_there_is_no_import_cycle() -> None:
    kept = {m: {d for d in deps if (m, d) not in CYCLE_EDGES_ALLOWED} for m, deps in EDGES.items()}
    cycle = _first_cycle(kept)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or ())


def test_every_allowed_cycle_edge_still_closes_a_cycle() -> None:
    stale = [f"{a} -> {b}" for a, b in sorted(CYCLE_EDGES_ALLOWED) if b not in EDGES[a] or not _reaches(EDGES, b, a)]
    assert not stale, "no longer in a cycle, remove from CYCLE_EDGES_ALLOWED: " + ", ".join(stale)


def test_the_cycle_checker_finds_a_cycle() -> None:
    assert _first_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _first_cycle({"a": {"b"}, "b": set()}) is None


def test_imports_flow_down_the_layers() -> None:
    wrong = []
    for module in sorted(MODULES):
        for dep in sorted(_internal(module)):
            here, there = _top(module), _top(dep)
            if here != there and RANKS[there] >= RANKS[here]:
                wrong.append(f"{module} -> {dep} ({here} rank {RANKS[here]}, {there} rank {RANKS[there]})")
    assert not wrong, "imports up or across the layers:\n" + "\n".join(wrong)


def test_every_package_has_a_rank() -> None:
    assert {_top(m) for m in MODULES} <= set(RANKS)


def test_control_imports_only_itself_and_the_bottom_floor() -> None:
    allowed = {"fleetctl.vehicle", "fleetctl.geo", "fleetctl.formation_geometry"}
    wrong = [
        f"{m} -> {d}"
        for m in MODULES
        if _top(m) == "control"
        for d in sorted(_internal(m))
        if _top(d) != "control" and d not in allowed
    ]
    assert not wrong


def test_mavsdk_is_imported_only_under_drivers_mavsdk() -> None:
    wrong = [
        f"{m} imports {d}"
        for m in MODULES
        for d in sorted(GRAPH[m])
        if d.split(".")[0] == "mavsdk" and not m.startswith("fleetctl.drivers.mavsdk")
    ]
    assert not wrong


def test_sim_imports_nothing_under_drivers() -> None:
    wrong = [f"{m} -> {d}" for m in MODULES if _top(m) == "sim" for d in sorted(_internal(m)) if _top(d) == "drivers"]
    assert not wrong


# --- sizes: modules, functions, positional parameters -----------------------------------------
# Violators let through, by path (and qualified name): none today; an entry is a debt, and one
# that no longer violates fails its test
SIZE_ALLOWED: set[str] = set()
LONG_FUNCTIONS_ALLOWED: set[str] = set()
POSITIONAL_ALLOWED: set[str] = set()


def _too_long(source: str) -> bool:
    """Over MAX_LINES lines, and no docstring line starting "Over 300 lines:" says why."""
    if len(source.splitlines()) <= MAX_LINES:
        return False
    doc = ast.get_docstring(ast.parse(source)) or ""
    return not any(line.startswith(SIZE_REASON) for line in doc.splitlines())


def _functions(source: str) -> list[tuple[str, int, int]]:
    """(qualified name, lines, positional parameters but a method's self/cls) of every function."""
    found: list[tuple[str, int, int]] = []

    def walk(node: ast.AST, prefix: str, in_class: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                names = [a.arg for a in child.args.posonlyargs + child.args.args]
                if in_class and names[:1] in (["self"], ["cls"]):
                    names = names[1:]
                found.append((prefix + child.name, child.end_lineno - child.lineno + 1, len(names)))
                walk(child, f"{prefix}{child.name}.", False)
            elif isinstance(child, ast.ClassDef):
                walk(child, f"{prefix}{child.name}.", True)
            else:
                walk(child, prefix, in_class)

    walk(ast.parse(source), "", False)
    return found


SOURCES = {str(p.relative_to(ROOT.parent)): p.read_text(encoding="utf-8") for p in ALL_MODULES.values()}
FUNCTIONS = {f"{path}:{name}": (lines, positional)
             for path, source in SOURCES.items() for name, lines, positional in _functions(source)}


def _judged(found: set[str], allowed: set[str], rule: str) -> None:
    assert not found - allowed, f"{rule}: {sorted(found - allowed)}"
    assert not allowed - found, f"no longer {rule}, remove from its allow-list: {sorted(allowed - found)}"


def test_no_module_is_over_the_size_limit_without_a_reason() -> None:
    _judged({path for path, source in SOURCES.items() if _too_long(source)}, SIZE_ALLOWED,
            f"over {MAX_LINES} lines without '{SIZE_REASON}' in the docstring")


def test_no_function_is_over_60_lines() -> None:
    _judged({name for name, (lines, _) in FUNCTIONS.items() if lines > MAX_FUNCTION_LINES},
            LONG_FUNCTIONS_ALLOWED, f"functions over {MAX_FUNCTION_LINES} lines")


def test_no_function_has_more_than_6_positional_parameters() -> None:
    _judged({name for name, (_, positional) in FUNCTIONS.items() if positional > MAX_POSITIONAL},
            POSITIONAL_ALLOWED, f"functions with more than {MAX_POSITIONAL} positional parameters")


def test_the_size_rules_read_sources_as_meant() -> None:
    body = "\n".join(f"    x{k} = {k}" for k in range(60))
    source = (f"def long(a, b, /, c, d, e, f, g, *, h):\n{body}\n"
              "class C:\n    def method(self, a, b, c, d, e, f):\n        def inner(a): pass\n")
    assert _functions(source) == [("long", 61, 7), ("C.method", 2, 6), ("C.method.inner", 1, 1)]
    filler = "\n" * MAX_LINES
    assert _too_long(f'"""Why.\n\nOver 300 lines: one table."""{filler}') is False
    assert _too_long(f'"""Why.\n\nIt is over 300 lines: one table."""{filler}') is True
    assert _too_long('"""Short."""\n') is False
    with pytest.raises(AssertionError, match="no longer"):
        _judged(set(), {"bench/gone.py"}, "over")


def test_the_checker_sees_a_cycle_and_an_upward_edge() -> None:
    """The graph is read correctly: known edges are in it, so the tests above can fail."""
    assert "fleetctl.vehicle" in _internal("fleetctl.flight.fanout")
    assert "fleetctl.control.swarm" in _internal("fleetctl.control.step")
    assert "mavsdk" in {d.split(".")[0] for d in GRAPH["fleetctl.drivers.mavsdk.vehicle"]}


SCIPY_PROBE = """
import sys
from typer.testing import CliRunner
import fleetctl.flight.mission as mission
from fleetctl.cli import app

at_first_tick = []
control_step = mission.control_step
def recording_step(*args, **kwargs):
    if not at_first_tick:
        at_first_tick.append(sorted(m for m in sys.modules if m in ("scipy.optimize", "scipy.special")))
    return control_step(*args, **kwargs)
mission.control_step = recording_step
result = CliRunner().invoke(app, sys.argv[1:])
assert result.exit_code == 0, result.output
print(at_first_tick[0], sorted(m for m in sys.modules if m in ("scipy.optimize", "scipy.special")))
"""


@pytest.mark.parametrize(
    ("flight", "loaded"),
    [
        (["hover"], []),  # the potential law: no scipy at all (about 47 MB less)
        (["track"], []),  # the UWB fix's chi-square gate is plain Python (estimation/chi_square.py)
        (["hover", "-c", "configs/sim-many.toml"], ["scipy.optimize", "scipy.special"]),  # the lattice's slots
        # (scipy.optimize imports scipy.special itself)
    ],
)
def test_a_flight_loads_scipy_only_for_the_laws_that_need_it_and_before_the_first_tick(tmp_path, flight, loaded):
    args = [*flight, "--sim", "--duration", "2", "--no-status", "--log", str(tmp_path / "f.jsonl")]
    done = subprocess.run(
        [sys.executable, "-c", SCIPY_PROBE, *args],
        capture_output=True, text=True, cwd=ROOT.parent, timeout=120, check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == f"{loaded} {loaded}"
