"""The layers of docs/architecture.md, read from the code's own imports: the core knows no bpy and
nothing above it, the Blender glue knows only the core, and no two modules import each other in a
circle, at module level or inside functions."""

import ast
import os

from tests.conftest import REPO

ADDON = os.path.join(REPO, "addon")
BLENDER_MODULES = ("bpy", "bmesh", "mathutils", "bl_ui", "addon_utils")


def addon_modules():
    """{dotted module name: path} of every module under addon/."""
    modules = {}
    for folder, folders, names in os.walk(ADDON):
        folders[:] = sorted(name for name in folders if name not in ("__pycache__", "wheels"))
        for name in sorted(names):
            if name.endswith(".py"):
                relative = os.path.relpath(os.path.join(folder, name), REPO)[:-len(".py")]
                dotted = relative.replace(os.sep, ".").removesuffix(".__init__")
                modules[dotted] = os.path.join(folder, name)
    return modules


def imports_of(module, path, known):
    """The addon modules and the other top-level packages that ``module`` imports anywhere in its file."""
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    found = set()
    with open(path, encoding="utf-8") as stream:
        tree = ast.parse(stream.read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in known)
    return {name if name in known or not name.startswith("addon") else _owner(name, known) for name in found}


def _owner(name, known):
    while name not in known:
        name = name.rpartition(".")[0]
    return name


def graph():
    modules = addon_modules()
    return {module: imports_of(module, path, modules) for module, path in modules.items()}


def test_the_core_imports_no_bpy_and_nothing_of_ours_outside_the_core():
    for module, imported in graph().items():
        if module.startswith("addon.core"):
            ours = {name for name in imported if name.startswith("addon")}
            assert all(name.startswith("addon.core") for name in ours), (module, ours)
            assert not {name.split(".")[0] for name in imported} & set(BLENDER_MODULES), module


def test_the_blender_glue_imports_only_the_core_and_itself():
    for module, imported in graph().items():
        if module.startswith("addon.blender"):
            ours = {name for name in imported if name.startswith("addon") and name != "addon"}
            assert all(name.startswith(("addon.core", "addon.blender")) for name in ours), (module, ours)


def test_no_module_imports_itself_through_others():
    modules = set(addon_modules())
    edges = {module: imported & modules for module, imported in graph().items()}
    visiting, done = set(), set()

    def visit(module, path):
        if module in done:
            return
        assert module not in visiting, " -> ".join(path + [module])
        visiting.add(module)
        for imported in sorted(edges[module] - {module}):
            if not (imported == "addon" or module.startswith(imported + ".")):  # a package's face, not a loop
                visit(imported, path + [module])
        visiting.discard(module)
        done.add(module)

    for module in sorted(edges):
        visit(module, [])
