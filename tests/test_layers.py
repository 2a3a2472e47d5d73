"""The layers run one way: gateware (hdl/) needs nothing above it, the models (sim/) need no
tool, the boards wrap the gateware. Every import statement of every module is read, those
inside functions too."""

import ast
import pathlib
import sys

import pytest


ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ("hdl", "sim", "gyrostab", "boards")
STDLIB = sys.stdlib_module_names

#: What each layer may import besides the standard library and itself.
ALLOWED = {
    "hdl": {"amaranth"},
    "sim": {"amaranth", "hdl", "numpy", "numba", "matplotlib"},
    "boards": {"amaranth", "amaranth_boards", "hdl", "gyrostab.verilog"},
    "gyrostab": None,       # the tools may import anything
}
#: Leaf modules: the standard library, Amaranth and these project modules only.
LEAVES = {
    "hdl/formats.py": set(),
    "hdl/params.py": {"hdl.formats"},
    "gyrostab/verilog.py": {"gyrostab"},
}


def package_of(path):
    return ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])


def imports(path, package):
    """The absolute names of the modules that ``path``, a module of ``package``, imports."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                yield ".".join(base + ([node.module] if node.module else []))
            else:
                yield node.module


def violations(path, package, allowed):
    own, bad = package.split(".")[0], []
    for name in imports(path, package):
        top = name.split(".")[0]
        if top in STDLIB or top == own:
            continue
        if not any(name == a or name.startswith(a + ".") for a in allowed):
            bad.append(name)
    return bad


MODULES = sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_one_way(path):
    layer = path.relative_to(ROOT).parts[0]
    allowed = ALLOWED[layer]
    if allowed is None:
        return
    bad = violations(path, package_of(path), allowed)
    assert not bad, f"{path.relative_to(ROOT)} imports {', '.join(bad)}"


@pytest.mark.parametrize("leaf", sorted(LEAVES))
def test_leaf_modules_import_no_other_project_module(leaf):
    path = ROOT / leaf
    allowed = {"amaranth"} | LEAVES[leaf]
    bad = [name for name in imports(path, package_of(path))
           if name.split(".")[0] not in STDLIB and name not in allowed
           and not name.startswith("amaranth.")]
    assert not bad, f"{leaf} imports {', '.join(bad)}"


def test_the_checker_sees_a_backward_arrow(tmp_path):
    # The check itself must be able to fail: a gateware module that imports a model.
    module = tmp_path / "probe.py"
    module.write_text("from sim.control import ControlModel\n"
                      "def f():\n    from .params import Config\n    import numpy\n")
    assert list(imports(module, "hdl")) == ["sim.control", "hdl.params", "numpy"]
    assert violations(module, "hdl", ALLOWED["hdl"]) == ["sim.control", "numpy"]


def test_importing_the_gateware_loads_no_model():
    # hdl.top and the board import neither numpy nor a model, nor the block registry.
    import subprocess
    code = ("import sys, hdl.top, boards.spartan3_starter; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numpy', 'sim', 'gyrostab') and m not in ('gyrostab', 'gyrostab.verilog')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "[]"


TEST_MODULES = sorted((ROOT / "tests").glob("test_*.py"))


@pytest.mark.parametrize("path", TEST_MODULES, ids=lambda p: p.name)
def test_test_modules_import_no_other_test_module(path):
    # What tests share lives in the kit (tests/kit.py and its siblings), not in a test module.
    bad = [name for name in imports(path, "") if name.split(".")[0].startswith("test_")]
    assert not bad, f"tests/{path.name} imports {', '.join(bad)}"
