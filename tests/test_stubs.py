"""The stubs python/graindem/_core.pyi stay in step with the compiled module graindem._core.

The compiled module is introspected (dir, inspect, __text_signature__) and the stub file is
parsed with ast, so a name added to, renamed in or dropped from either side fails here.
"""
from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from graindem import _core

STUB = Path(_core.__file__).with_name("_core.pyi")


def _public(names) -> set[str]:
    return {n for n in names if not n.startswith("_")}


def _stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text(encoding="utf-8"), filename=str(STUB))


def _stub_members(body) -> dict[str, list[ast.AST]]:
    """Name -> definitions (a property and its setter are two defs of one name)."""
    out: dict[str, list[ast.AST]] = {}
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out.setdefault(node.name, []).append(node)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.setdefault(node.target.id, []).append(node)
    return out


STUB_MODULE = _stub_members(_stub_tree().body)
STUB_CLASSES = {n: _stub_members(d[0].body) for n, d in STUB_MODULE.items() if isinstance(d[0], ast.ClassDef)}
RUNTIME_CLASSES = sorted(n for n in _public(dir(_core)) if inspect.isclass(getattr(_core, n)))


def _decorators(node: ast.FunctionDef) -> set[str]:
    return {ast.unparse(d) for d in node.decorator_list}


def _stub_params(node: ast.FunctionDef, drop_self: bool) -> list[tuple[str, bool]]:
    """(name, has default) of each parameter of a stub def."""
    args = node.args.posonlyargs + node.args.args
    with_default = [False] * (len(args) - len(node.args.defaults)) + [True] * len(node.args.defaults)
    params = list(zip([a.arg for a in args], with_default))
    params += [(a.arg, d is not None) for a, d in zip(node.args.kwonlyargs, node.args.kw_defaults)]
    return params[1:] if drop_self else params


def _runtime_params(obj) -> list[tuple[str, bool]] | None:
    """(name, has default) from __text_signature__, or None where the core does not give one."""
    if getattr(obj, "__text_signature__", None) is None:
        return None
    sig = inspect.signature(obj)
    return [(p.name, p.default is not inspect.Parameter.empty) for p in sig.parameters.values()]


def _first_def(defs, what: str) -> ast.FunctionDef:
    funcs = [d for d in defs if isinstance(d, ast.FunctionDef)]
    assert funcs, f"{what} is not a def in the stubs"
    return funcs[0]


def test_module_names_match():
    runtime = _public(dir(_core)) - {n for n in dir(_core) if inspect.ismodule(getattr(_core, n))}
    stub = _public(STUB_MODULE)
    assert runtime - stub == set(), "in graindem._core but not in _core.pyi"
    assert stub - runtime == set(), "in _core.pyi but not in graindem._core"
    assert "__version__" in STUB_MODULE


@pytest.mark.parametrize("cls", RUNTIME_CLASSES)
def test_class_members_match(cls):
    runtime = _public(vars(getattr(_core, cls)))
    stub = _public(STUB_CLASSES[cls])
    assert runtime - stub == set(), f"members of {cls} missing from _core.pyi"
    assert stub - runtime == set(), f"members of {cls} in _core.pyi but not in graindem._core"


@pytest.mark.parametrize("name", sorted(n for n in _public(dir(_core)) if inspect.isbuiltin(getattr(_core, n))))
def test_function_parameters_match(name):
    runtime = _runtime_params(getattr(_core, name))
    assert runtime is not None, f"{name} has no __text_signature__ to check against"
    assert _stub_params(_first_def(STUB_MODULE[name], name), drop_self=False) == runtime


def _members(kind: str) -> list[tuple[str, str]]:
    """(class, member) pairs of the given kind of runtime attribute."""
    out = []
    for cls in RUNTIME_CLASSES:
        for name, attr in vars(getattr(_core, cls)).items():
            if name.startswith("_"):
                continue
            static = isinstance(attr, staticmethod)
            if kind == "static" and static:
                out.append((cls, name))
            elif kind == "method" and not static and inspect.ismethoddescriptor(attr) and not inspect.isdatadescriptor(attr):
                out.append((cls, name))
            elif kind == "property" and inspect.isdatadescriptor(attr):
                out.append((cls, name))
    return out


@pytest.mark.parametrize("cls,name", _members("method"))
def test_method_parameters_match(cls, name):
    runtime = _runtime_params(getattr(getattr(_core, cls), name))
    if runtime is None:
        pytest.skip(f"{cls}.{name} has no __text_signature__")
    # Unbound, a method's signature keeps its receiver ($self), as the stub's def does.
    assert _stub_params(_first_def(STUB_CLASSES[cls][name], name), drop_self=False) == runtime


@pytest.mark.parametrize("cls,name", _members("static"))
def test_static_methods_are_static_in_stub(cls, name):
    node = _first_def(STUB_CLASSES[cls][name], name)
    assert "staticmethod" in _decorators(node)
    runtime = _runtime_params(getattr(getattr(_core, cls), name))
    if runtime is not None:
        assert _stub_params(node, drop_self=False) == runtime


def _writable(attr: str) -> bool:
    """Whether the core property accepts assignment (its current value written back)."""
    sim = _core.Simulation((0.0, 0.0, -9.81), 0)
    try:
        setattr(sim, attr, getattr(sim, attr))
    except AttributeError:
        return False
    except ValueError:
        # A setter exists but refuses the value (dt = 0 without particles).
        return True
    return True


@pytest.mark.parametrize("cls,name", [m for m in _members("property") if m[0] == "Simulation"])
def test_properties_and_setters_match(cls, name):
    defs = [d for d in STUB_CLASSES[cls][name] if isinstance(d, ast.FunctionDef)]
    assert any("property" in _decorators(d) for d in defs), f"{cls}.{name} is not a @property in the stubs"
    has_setter = any(f"{name}.setter" in _decorators(d) for d in defs)
    assert has_setter == _writable(name), f"{cls}.{name}: setter in stub = {has_setter}"


def test_constructor_parameters_match():
    runtime = _runtime_params(_core.Simulation)
    assert runtime is not None
    assert _stub_params(_first_def(STUB_CLASSES["Simulation"]["__init__"], "__init__"), drop_self=True) == runtime


def test_stub_checker_sees_a_missing_name():
    # The comparison itself must be able to fail: drop one def and it must be noticed.
    tree = _stub_tree()
    sim = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Simulation")
    runtime = _public(vars(_core.Simulation))
    before = runtime - _public(_stub_members(sim.body))
    sim.body = [n for n in sim.body if not (isinstance(n, ast.FunctionDef) and n.name == "wall_torque")]
    assert runtime - _public(_stub_members(sim.body)) - before == {"wall_torque"}
