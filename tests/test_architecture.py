"""The package's import graph: layers that import only downwards, no cycle, no private names.

Read from the source (every ``import`` statement, function-local ones included), so a test run
does not depend on what happens to be imported already.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "dyne_torchrl"

#: Lowest first. A part may import its own layer's and lower layers' parts, never a higher one's.
LAYERS = [
    {"cache", "checkpoint", "provenance"},  # files: artifact cache, checkpoints; code revision
    {"modules"},  # networks
    {"envs"},  # TorchRL env glue over the tasks of envs/ (dyne_envs)
    {"data"},  # random-behaviour datasets, plan returns
    {"objectives"},  # the paper's equations as losses
    {"embedding", "lean_update"},  # embedding training; the default TD3 update
    {
        "config",
        "evaluation",
        "monitoring",
        "run_loop",
    },  # the typed settings; the loop's pieces and checkpoints
    {"agents"},  # one module per agent kind: its builder, runtime object and update
    {"builders"},  # the assembly the agents share (embedding, envs, collector, logger)
    {"results"},  # documents from finished runs: tables, statistics, verdicts, plots
    {"__init__"},
]
LAYER = {part: index for index, parts in enumerate(LAYERS) for part in parts}

# Repeated blocks: `duplicates --repo dyne_torchrl` pairs no 6 lines of code inside the package but
# these declarations, whose shape is not logic written twice:
# - imposed by TorchRL's LossModule key protocol (`_AcceptedKeys` dataclass, `default_keys`,
#   `tensor_keys`, `out_keys`): objectives/dyne.py ~ objectives/state_action.py,
#   objectives/decoder.py ~ objectives/state_action.py;
# - TensorDictModule constructors, sizes then `in_key(s)` / `out_key(s)` keywords (tensordict's
#   convention), for the mirrored DynE reference arguments (action_dim, k, embed_dim, hidden,
#   layers): modules/action_embedding.py ActionEncoder ~ ActionDecoder; modules/state_action.py
#   StateEncoder ~ FramePredictor;
# - signatures and fields that list the same settings with their defaults (not TorchRL's): the
#   fields of embedding/config.py's ActionEmbeddingSettings; data/pixel_windows.py's
#   pixel_dataset_bytes ~ make_pixel_window_dataset ~ modules/state_action.py StateActionDynE;
#   and the one-line size properties of the two window datasets (data/windows.py ~
#   data/pixel_windows.py); the dataset hooks each embedding's settings override
#   (`_dataset_settings`, `data_key`, `dataset`: embedding/config.py StateEmbeddingSettings ~
#   PixelEmbeddingSettings).


def _part(path: Path) -> str:
    """The top-level part of the package a file belongs to (``embedding``, ``builders``...)."""
    return path.relative_to(PACKAGE).with_suffix("").parts[0]


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """``(module, names)`` of every ``from dyne_torchrl... import names`` / ``import`` in a file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("dyne_torchrl"):
            found.append((node.module, [alias.name for alias in node.names]))
        elif isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.startswith("dyne_torchrl")]
    return found


def _target(module: str, names: list[str]) -> str:
    """The part an import reaches: ``dyne_torchrl.embedding.stages`` -> ``embedding``;
    ``from dyne_torchrl import builders`` -> ``builders``."""
    parts = module.split(".")[1:]
    if parts:
        return parts[0]
    return names[0] if names else "__init__"


def _edges() -> set[tuple[str, str]]:
    edges = set()
    for path in PACKAGE.rglob("*.py"):
        for module, names in _imports(path):
            targets = (
                {_target(module, [name]) for name in names}
                if module == "dyne_torchrl"
                else {_target(module, names)}
            )
            edges |= {(_part(path), target) for target in targets if target != _part(path)}
    return edges


def test_every_part_has_a_layer():
    parts = {_part(path) for path in PACKAGE.rglob("*.py")}
    assert parts <= set(LAYER), f"give these a layer in LAYERS: {sorted(parts - set(LAYER))}"


@pytest.mark.parametrize(("source", "target"), sorted(_edges()))
def test_imports_run_downwards(source, target):
    assert LAYER[target] <= LAYER[source], (
        f"{source} (layer {LAYER[source]}) imports {target} (layer {LAYER[target]}), a higher one"
    )


def test_no_import_cycle_between_parts():
    graph: dict[str, set[str]] = {}
    for source, target in _edges():
        graph.setdefault(source, set()).add(target)

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        for nxt in graph.get(start, ()):
            if nxt == goal or (nxt not in seen and reaches(nxt, goal, seen | {nxt})):
                return True
        return False

    cycles = sorted(part for part in graph if reaches(part, part, {part}))
    assert not cycles, f"these parts import themselves through others: {cycles}"


def _module_edges() -> dict[str, set[str]]:
    """``{module: modules it imports}`` over the package's files, by dotted name
    (``dyne_torchrl.results.report``): the parts' graph above sees a package as one node."""

    def module_of(path: Path) -> str:
        relative = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = relative.parts[:-1] if relative.name == "__init__" else relative.parts
        return ".".join(parts)

    modules = {module_of(path) for path in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        source = module_of(path)
        for module, names in _imports(path):
            reached = {f"{module}.{name}" for name in names} & modules or {module}
            graph.setdefault(source, set()).update(reached & modules - {source})
    return graph


def test_no_import_cycle_between_modules():
    """Inside a part too (``results/``, ``embedding/``...): no module imports itself through
    others, function-local imports included."""
    graph = _module_edges()

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        for nxt in graph.get(start, ()):
            if nxt == goal or (nxt not in seen and reaches(nxt, goal, seen | {nxt})):
                return True
        return False

    assert len(graph) > 40  # the graph was read (every module of the package)
    cycles = sorted(module for module in graph if reaches(module, module, {module}))
    assert not cycles, f"these modules import themselves through others: {cycles}"


def test_no_private_name_crosses_a_module():
    private = [
        f"{path.relative_to(PACKAGE)}: from {module} import {name}"
        for path in PACKAGE.rglob("*.py")
        for module, names in _imports(path)
        for name in names
        if name.startswith("_") and not name.startswith("__")
    ]
    assert not private, private


def test_every_subpackage_is_installed():
    """pyproject.toml lists the packages by hand: a new folder missing there installs as
    nothing outside an editable install."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+

    listed = set(
        tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["tool"]["setuptools"][
            "packages"
        ]
    )
    folders = {
        "dyne_torchrl" + "".join(f".{part}" for part in p.parent.relative_to(PACKAGE).parts)
        for p in PACKAGE.rglob("__init__.py")
    }
    assert folders <= listed


def test_the_lean_update_reads_networks_through_their_own_api():
    """``lean_update`` runs the actor and critic through their functional forwards: what it
    imports from ``modules`` are functions, no network class to look inside."""
    import importlib

    from torch import nn

    for module, names in _imports(PACKAGE / "lean_update.py"):
        if module.startswith("dyne_torchrl.modules"):
            for name in names:
                imported = getattr(importlib.import_module(module), name)
                assert not (isinstance(imported, type) and issubclass(imported, nn.Module)), name
