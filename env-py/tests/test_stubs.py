"""The .pyi stubs describe exactly what the native binary exports (names and signatures)."""

import ast
import inspect
from pathlib import Path

import quadmanip
from quadmanip import _native

STUB = Path(quadmanip.__file__).with_name("_native.pyi")


def stub_members():
    tree = ast.parse(STUB.read_text())
    funcs, classes = {}, {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            funcs[node.name] = node
        elif isinstance(node, ast.ClassDef):
            classes[node.name] = {n.name: n for n in node.body if isinstance(n, ast.FunctionDef)}
    return funcs, classes


def params(fn: ast.FunctionDef):
    return [a.arg for a in fn.args.args if a.arg != "self"]


def test_stub_matches_binary():
    funcs, classes = stub_members()
    public = {n for n in dir(_native) if not n.startswith("_")}
    assert public == set(funcs) | set(classes), public ^ (set(funcs) | set(classes))
    for name, fn in funcs.items():
        sig = inspect.signature(getattr(_native, name))
        assert list(sig.parameters) == params(fn), name
    for cname, members in classes.items():
        cls = getattr(_native, cname)
        native = {n for n in dir(cls) if not n.startswith("_")}
        stubbed = {n for n in members if not n.startswith("_")}
        assert native == stubbed, (cname, native ^ stubbed)
        for mname, fn in members.items():
            if mname == "__init__":
                sig = inspect.signature(cls)
                assert list(sig.parameters) == params(fn), cname
            else:
                attr = inspect.getattr_static(cls, mname)
                is_prop = any(isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list)
                if not callable(attr):
                    assert is_prop, (cname, mname, "is an attribute in the binary; stub it as a property")
                    continue
                assert not is_prop, (cname, mname)
                sig = inspect.signature(getattr(cls, mname))
                assert [p for p in sig.parameters if p != "self"] == params(fn), (cname, mname)


def test_py_typed_is_shipped():
    assert STUB.with_name("py.typed").exists()
