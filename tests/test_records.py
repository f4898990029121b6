"""rfob_cli.records.frozen against the reference, ``@dataclass(frozen=True)`` itself.

Each behaviour is checked on twin classes, one made by each decorator, so a
difference in binding, defaults, messages, repr, equality, hash, freezing,
``replace``, ``asdict``, pickling or the signature fails here.
"""

from __future__ import annotations

import builtins
import copy
import dataclasses
import inspect
import pickle
import sys
from dataclasses import FrozenInstanceError, dataclass, field

import numpy as np
import pytest

from rfob_cli.records import frozen


def _twins(eq=True):
    def body():
        return {
            "__annotations__": {"a": "float", "b": "int", "c": "tuple", "d": "str"},
            "__doc__": "A record.",
            "b": 2,
            "c": field(default_factory=tuple),
            "d": field(default="x", repr=False, compare=False),
        }

    ref = dataclass(frozen=True, eq=eq)(type("Rec", (), body()))
    ours = frozen(eq=eq)(type("Rec", (), body()))
    return ref, ours


# Module-level twins: pickle finds classes by their qualified name.
@dataclass(frozen=True)
class RefPickled:
    """A record."""

    x: float
    y: tuple = ()


@frozen
class OursPickled:
    """A record."""

    x: float
    y: tuple = ()


def _outcome(fn):
    try:
        return ("ok", fn())
    except Exception as exc:  # the exception type and message are compared
        return (type(exc).__name__, str(exc))


CALLS = [
    ((1.0,), {}),
    ((1.0, 3), {}),
    ((1.0, 3, (4,), "y"), {}),
    ((), {"a": 1.0, "d": "z"}),
    ((1.0,), {"c": (5,)}),
    ((), {}),  # missing a
    ((1.0, 3, (), "y", 9), {}),  # too many positional
    ((1.0,), {"a": 2.0}),  # a twice
    ((1.0,), {"e": 2.0}),  # unknown keyword
]


@pytest.mark.parametrize("args, kwargs", CALLS)
def test_binding_matches_the_dataclass(args, kwargs):
    ref, ours = _twins()
    r, o = _outcome(lambda: ref(*args, **kwargs)), _outcome(lambda: ours(*args, **kwargs))
    assert r[0] == o[0]
    if r[0] == "ok":
        assert dataclasses.asdict(r[1]) == dataclasses.asdict(o[1])
        assert repr(r[1]) == repr(o[1])
    else:
        assert r[1].replace("Rec.__init__()", "__init__()") .split("__init__() ")[-1] == \
            o[1].split("__init__() ")[-1]


def test_missing_arguments_are_named_as_the_dataclass_names_them():
    ref = dataclass(frozen=True)(type("R", (), {"__annotations__": {"a": "int", "b": "int", "c": "int"}}))
    ours = frozen(type("R", (), {"__annotations__": {"a": "int", "b": "int", "c": "int"}}))
    for args in [(), (1,), (1, 2), (1, 2, 3, 4)]:
        with pytest.raises(TypeError) as r:
            ref(*args)
        with pytest.raises(TypeError) as o:
            ours(*args)
        assert str(r.value).split("__init__() ")[-1] == str(o.value).split("__init__() ")[-1]


def test_default_factory_is_called_per_instance():
    _, ours = _twins()
    one, two = ours(1.0, c=None), ours(1.0)
    assert one.c is None and two.c == ()
    Lst = frozen(type("Lst", (), {"__annotations__": {"v": "list"}, "v": field(default_factory=list)}))
    assert Lst().v is not Lst().v


@pytest.mark.parametrize("eq", [True, False])
def test_equality_and_hash_match_the_dataclass(eq):
    ref, ours = _twins(eq)
    for cls in (ref, ours):
        a, b, c = cls(1.0, d="p"), cls(1.0, d="q"), cls(2.0)
        assert (a == b) is eq  # d has compare=False
        assert (a == c) is False
        assert a.__eq__(object()) is NotImplemented
        if eq:
            assert hash(a) == hash(b) and hash(a) == hash(cls(1.0))
        else:
            assert hash(a) == object.__hash__(a)
    assert (ref(1.0) == ours(1.0)) is False  # different classes never compare equal


def test_hash_of_an_unhashable_field_fails_as_for_the_dataclass():
    ref = dataclass(frozen=True)(type("A", (), {"__annotations__": {"x": "object"}}))
    ours = frozen(type("A", (), {"__annotations__": {"x": "object"}}))
    for cls in (ref, ours):
        with pytest.raises(TypeError, match="unhashable"):
            hash(cls(np.zeros(2)))


def test_instances_are_frozen():
    ref, ours = _twins()
    for cls in (ref, ours):
        obj = cls(1.0)
        with pytest.raises(FrozenInstanceError, match="cannot assign to field 'a'"):
            obj.a = 2.0
        with pytest.raises(FrozenInstanceError, match="cannot assign to field 'new'"):
            obj.new = 2.0
        with pytest.raises(FrozenInstanceError, match="cannot delete field 'a'"):
            del obj.a
        assert obj.a == 1.0


def test_dataclass_api_works_on_records():
    ref, ours = _twins()
    r, o = ref(1.0, 3), ours(1.0, 3)
    assert dataclasses.is_dataclass(o) and dataclasses.is_dataclass(ours)
    assert [f.name for f in dataclasses.fields(o)] == [f.name for f in dataclasses.fields(r)]
    assert ours.__match_args__ == ref.__match_args__ == ("a", "b", "c", "d")
    assert dataclasses.replace(o, b=7) == ours(1.0, 7)
    assert dataclasses.astuple(o) == dataclasses.astuple(r)
    assert copy.deepcopy(o) == o and copy.copy(o) == o
    match o:
        case ours(a, b):
            assert (a, b) == (1.0, 3)
        case _:
            pytest.fail("no match")


def test_post_init_runs_and_may_set_fields():
    def body():
        def __post_init__(self):
            if self.x < 0:
                raise ValueError("x must be >= 0")
            object.__setattr__(self, "y", 2 * self.x)

        return {"__annotations__": {"x": "float", "y": "float"}, "y": field(default=0.0), "__post_init__": __post_init__}

    for cls in (dataclass(frozen=True)(type("P", (), body())), frozen(type("P", (), body()))):
        assert cls(2.0).y == 4.0
        with pytest.raises(ValueError, match="x must be >= 0"):
            cls(-1.0)


def test_init_false_fields_get_their_default():
    def body():
        return {"__annotations__": {"x": "float", "n": "int"}, "n": field(default=5, init=False)}

    ref, ours = dataclass(frozen=True)(type("F", (), body())), frozen(type("F", (), body()))
    assert ours(1.0).n == ref(1.0).n == 5
    with pytest.raises(TypeError, match="unexpected keyword argument 'n'"):
        ours(1.0, n=3)


def test_pickle_round_trip():
    for obj in (RefPickled(1.5, (2,)), OursPickled(1.5, (2,))):
        back = pickle.loads(pickle.dumps(obj))
        assert back == obj and type(back) is type(obj)


def test_signature_is_the_fields():
    assert str(inspect.signature(OursPickled)) == str(inspect.signature(RefPickled))
    assert list(inspect.signature(_twins()[1]).parameters) == ["a", "b", "c", "d"]


def test_recursive_repr_does_not_loop():
    ours = frozen(type("Box", (), {"__annotations__": {"items": "list"}}))
    box = ours([])
    box.items.append(box)
    assert repr(box) == "Box(items=[...])"


def test_a_class_that_defines_its_own_methods_keeps_or_refuses_them():
    def own_repr(self):
        return "mine"

    cls = frozen(type("R", (), {"__annotations__": {"x": "int"}, "__repr__": own_repr}))
    assert repr(cls(1)) == "mine"
    with pytest.raises(TypeError, match="defines no __slots__, __init__"):
        frozen(type("S", (), {"__annotations__": {"x": "int"}, "__init__": lambda self: None}))
    with pytest.raises(TypeError, match="no InitVar or keyword-only fields"):
        frozen(type("K", (), {"__annotations__": {"x": "int"}, "x": field(kw_only=True)}))
    with pytest.raises(TypeError, match="no InitVar or keyword-only fields"):
        frozen(type("V", (), {"__annotations__": {"x": dataclasses.InitVar[int]}}))
    with pytest.raises(TypeError, match="non-default argument 'y' follows default argument"):
        frozen(type("T", (), {"__annotations__": {"x": "int", "y": "int"}, "x": 1}))


def test_defining_a_record_compiles_no_code(monkeypatch):
    # the point of the module: the dataclass machinery writes and execs source for each method
    calls = []
    real_exec = builtins.exec

    def counting_exec(src, *args, **kwargs):
        if isinstance(src, str):
            calls.append(src)
        return real_exec(src, *args, **kwargs)

    monkeypatch.setattr(builtins, "exec", counting_exec)
    frozen(type("Z", (), {"__annotations__": {"x": "int", "y": "int"}, "y": 0}))
    assert calls == []
    dataclass(frozen=True)(type("Z", (), {"__annotations__": {"x": "int", "y": "int"}, "y": 0}))
    assert len(calls) >= 4  # the reference does compile: the check above can fail


def test_every_result_class_of_the_package_is_a_record():
    # the modules a command imports define their results with @frozen, not @dataclass(frozen=True)
    import importlib
    import pathlib

    import rfob_cli

    root = pathlib.Path(rfob_cli.__file__).parent
    offenders = []
    for path in root.rglob("*.py"):
        if path.name == "records.py":
            continue
        text = path.read_text()
        if "dataclass(frozen=True" in text:
            offenders.append(str(path.relative_to(root)))
    assert offenders == []
    design = importlib.import_module("rfob_cli.synthesis.rules").Design
    assert design.__init__ is sys.modules["rfob_cli.records"]._init


def test_a_class_without_docstring_is_documented_as_the_dataclass_documents_it(monkeypatch):
    ref, ours = (deco(type("Rec", (), {"__annotations__": {"a": "float", "b": "int"}, "b": 2}))
                 for deco in (dataclass(frozen=True), frozen))
    assert ours.__doc__ == ref.__doc__ == "Rec(a: 'float', b: 'int' = 2)"
    parsed = []
    real_parse = __import__("ast").parse
    monkeypatch.setattr("ast.parse", lambda *a, **k: parsed.append(a) or real_parse(*a, **k))
    frozen(type("Doc", (), {"__annotations__": {"a": "float"}}))
    assert parsed == []  # no text signature parsed (start-up)
