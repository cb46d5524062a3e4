"""The package's rooms import one way: sim < data < models < planning < policy < integrations <
experiments < benchmarks < cli, and no module imports itself back through others (no circle).

Read from the source with ``ast`` (function-local imports count too), so nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

from fixture_paths import ROOT

PACKAGE = ROOT / "lerobot_advcurio"
# Lowest first. `stock_cli` and `threads` are leaves (they import nothing of the package): every room may use them.
ROOMS = [
    "stock_cli",
    "threads",
    "sim",
    "data",
    "models",
    "planning",
    "policy",
    "integrations",
    "experiments",
    "benchmarks",
    "cli",
]


def _module_name(path: Path) -> str:
    parts = ("lerobot_advcurio", *path.relative_to(PACKAGE).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Package modules ``path`` imports (``from a.b import c`` counts as ``a.b.c`` when that is a module)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found |= {f"{target}.{a.name}" for a in node.names}
    return {m for m in found if m in MODULES}


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _room(module: str) -> str:
    return module.split(".")[1] if "." in module else "<root>"


def test_every_module_lives_in_a_room():
    assert {_room(m) for m in MODULES} - {"<root>"} <= set(ROOMS), "a new top-level folder: give it a room here"


def test_imports_never_reach_a_higher_room():
    rank = {room: i for i, room in enumerate(ROOMS)}
    wrong = []
    for module, path in MODULES.items():
        if module == "lerobot_advcurio":  # the package root runs the registration (integrations)
            continue
        for target in _imports(path):
            if target == "lerobot_advcurio":
                wrong.append(f"{module} imports the package root")
            elif rank[_room(target)] > rank[_room(module)]:
                wrong.append(f"{module} ({_room(module)}) imports {target} ({_room(target)})")
    assert not wrong, "imports from a lower room to a higher one:\n" + "\n".join(sorted(wrong))


def test_stock_cli_and_threads_are_leaves():
    assert not _imports(MODULES["lerobot_advcurio.stock_cli"])
    assert not _imports(MODULES["lerobot_advcurio.threads"])


def test_no_import_circles():
    graph = {m: {t for t in _imports(p) if t != m and not m.startswith(t + ".")} for m, p in MODULES.items()}
    # a package's __init__ importing its own submodules is not a circle of concern
    circles, state = [], {}

    def visit(m, stack):
        state[m] = "open"
        for t in sorted(graph[m]):
            if state.get(t) == "open":
                circles.append(" -> ".join([*stack[stack.index(t) :], t]))
            elif t not in state:
                visit(t, [*stack, t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not circles, "import circles:\n" + "\n".join(circles)


# ----------------------------------------------------------------------------------------------
# size: a module says what it owns in a docstring and stays readable in one sitting

MAX_MODULE_LINES = 500
MAX_CLASS_LINES = 250
# the modules and classes allowed past the limits, each with its reason (a test keeps the list true)
LONG_MODULES = {
    "lerobot_advcurio.policy.modeling_advcurio": "LeRobot builds one PreTrainedPolicy class per policy type, "
    "and AdvCurioPolicy's training loss, planning and RTC interface live on it",
    "lerobot_advcurio.policy.configuration_advcurio": "one LeRobot PreTrainedConfig: its fields are the "
    "--policy.* flags, and most of the lines are their documentation",
    "lerobot_advcurio.benchmarks.suite": "advcurio-benchmark's sections, one function each, share the "
    "paired-timing helpers",
    "lerobot_advcurio.data.collect": "collection's staging format is shared by the writer, resume and the "
    "recorded-settings check",
    "lerobot_advcurio.data.robonet": "RoboNet's HDF5 layout and its quirks in one reader and converter",
    "lerobot_advcurio.models.predictor": "the SAVP-style predictor is one nn.Module with its rollout",
}
LONG_CLASSES = {
    "lerobot_advcurio.policy.modeling_advcurio.AdvCurioPolicy": LONG_MODULES[
        "lerobot_advcurio.policy.modeling_advcurio"
    ],
    "lerobot_advcurio.policy.configuration_advcurio.AdvCurioConfig": LONG_MODULES[
        "lerobot_advcurio.policy.configuration_advcurio"
    ],
    "lerobot_advcurio.models.predictor.FlowPredictor": LONG_MODULES["lerobot_advcurio.models.predictor"],
    "lerobot_advcurio.sim.env.BinArmEnv": "a gymnasium Env: reset, step, render and the LeRobot env hooks",
    "lerobot_advcurio.experiments.state.explore.Explorer": "MAX's explore loop: model fitting, planning and "
    "the SAC task policy share its buffers",
}


def _sizes():
    modules, classes = {}, {}
    for module, path in MODULES.items():
        text = path.read_text()
        modules[module] = len(text.splitlines())
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                classes[f"{module}.{node.name}"] = node.end_lineno - node.lineno + 1
    return modules, classes


def test_modules_and_classes_stay_small_or_are_named_exceptions():
    modules, classes = _sizes()
    long_modules = {m for m, n in modules.items() if n > MAX_MODULE_LINES}
    long_classes = {c for c, n in classes.items() if n > MAX_CLASS_LINES}
    assert long_modules <= set(LONG_MODULES), {m: modules[m] for m in long_modules - set(LONG_MODULES)}
    assert long_classes <= set(LONG_CLASSES), {c: classes[c] for c in long_classes - set(LONG_CLASSES)}
    # an exception that no longer needs its reason leaves the list
    assert set(LONG_MODULES) <= long_modules, set(LONG_MODULES) - long_modules
    assert set(LONG_CLASSES) <= long_classes, set(LONG_CLASSES) - long_classes


def test_every_module_opens_with_a_docstring_saying_what_it_owns():
    missing = [
        m for m, p in MODULES.items() if p.read_text().strip() and not ast.get_docstring(ast.parse(p.read_text()))
    ]
    assert not missing, missing
