"""Frozen result records: dataclasses whose methods are not compiled at import.

Every result of ``rfob`` is a frozen dataclass.  :func:`dataclasses.dataclass`
writes the source of ``__init__``, ``__repr__``, ``__eq__``, ``__hash__``,
``__setattr__`` and ``__delattr__`` of each class and compiles it with
``exec`` when the class is defined: ~0.1 ms a method, ~15 ms for the 23
classes that ``rfob design`` imports (measured with a counting ``exec``), a
tenth of its whole start-up beyond ``import typer, rich, numpy``.
:func:`frozen` makes the same dataclass (``fields``, ``replace``,
``asdict``, ``is_dataclass``, ``__match_args__`` and ``__dataclass_fields__``
are the standard ones) and gives it generic methods, written once here and
shared by every record, with the semantics of ``@dataclass(frozen=True)``:

* ``__init__`` binds positional and keyword arguments in field order, fills
  defaults and ``default_factory`` values, calls ``__post_init__`` and
  raises the same ``TypeError`` for a missing, repeated or unknown argument;
* ``__repr__`` is ``Name(a=1, b=2)`` over the fields with ``repr=True``;
* ``__eq__`` compares the fields with ``compare=True`` of two instances of
  the same class (``NotImplemented`` otherwise) and ``__hash__`` hashes them
  (``eq=False`` keeps identity equality and hash, as the dataclass does);
* assigning or deleting an attribute raises
  :class:`dataclasses.FrozenInstanceError`.

Instances are plain objects with a ``__dict__``, so ``copy``, ``pickle``
and :func:`dataclasses.replace` work as for any dataclass.  Binding is a
loop in Python that writes the instance's ``__dict__``; the frozen
dataclass's generated ``__init__`` calls ``object.__setattr__`` a field, so
the two cost about the same (ten fields, five given positionally: 3.5 us
against 3.6 us; all ten by keyword: 6.0 us against 4.8 us).
``tests/test_records.py`` checks every behaviour against
``@dataclass(frozen=True)`` itself.
"""

from __future__ import annotations

import dataclasses
import reprlib
from typing import Any, Callable, TypeVar

__all__ = ["frozen"]

T = TypeVar("T", bound=type)

_MISSING = dataclasses.MISSING


def _init(self, *args, **kwargs) -> None:
    cls = type(self)
    spec = cls.__record_init__
    d = self.__dict__  # the frozen dataclass's __init__ also bypasses __setattr__ (object.__setattr__)
    if len(args) > len(spec):
        required = sum(1 for _, default, factory in spec if default is _MISSING and factory is _MISSING)
        takes = f"{len(spec) + 1}" if required == len(spec) else f"from {required + 1} to {len(spec) + 1}"
        raise TypeError(f"{cls.__qualname__}.__init__() takes {takes} positional arguments "
                        f"but {len(args) + 1} were given")
    for (name, _, _), value in zip(spec, args):
        d[name] = value
    missing = []
    for name, default, factory in spec[len(args):]:
        if name in kwargs:
            d[name] = kwargs.pop(name)
        elif default is not _MISSING:
            d[name] = default
        elif factory is not _MISSING:
            d[name] = factory()
        else:
            missing.append(name)
    if kwargs:
        name = next(iter(kwargs))
        if any(name == s[0] for s in spec):
            raise TypeError(f"{cls.__qualname__}.__init__() got multiple values for argument '{name}'")
        raise TypeError(f"{cls.__qualname__}.__init__() got an unexpected keyword argument '{name}'")
    if missing:
        quoted = [repr(n) for n in missing]  # as CPython words it: 'a', 'a' and 'b', 'a', 'b', and 'c'
        names = quoted[0] if len(quoted) == 1 else (
            " and ".join(quoted) if len(quoted) == 2 else ", ".join(quoted[:-1]) + ", and " + quoted[-1])
        raise TypeError(f"{cls.__qualname__}.__init__() missing {len(missing)} required positional argument"
                        f"{'s' if len(missing) > 1 else ''}: {names}")
    for name, default, factory in cls.__record_fixed__:  # fields with init=False
        d[name] = default if default is not _MISSING else factory()
    if cls.__record_post_init__:
        self.__post_init__()


@reprlib.recursive_repr()
def _repr(self) -> str:
    cls = type(self)
    return f"{cls.__qualname__}(" + ", ".join(f"{n}={getattr(self, n)!r}" for n in cls.__record_repr__) + ")"


def _eq(self, other: Any) -> Any:
    if other.__class__ is not self.__class__:
        return NotImplemented
    names = type(self).__record_compare__
    return tuple(getattr(self, n) for n in names) == tuple(getattr(other, n) for n in names)


def _hash(self) -> int:
    return hash(tuple(getattr(self, n) for n in type(self).__record_hash__))


def _setattr(self, name: str, value: Any) -> None:
    raise dataclasses.FrozenInstanceError(f"cannot assign to field {name!r}")


def _delattr(self, name: str) -> None:
    raise dataclasses.FrozenInstanceError(f"cannot delete field {name!r}")


class _Signature:
    """``inspect.signature(cls)``: the fields, as the dataclass's ``__init__`` would show them."""

    def __get__(self, obj: Any, owner: type) -> Any:
        if obj is not None:  # an instance is not callable: no signature, as for a dataclass
            raise AttributeError("__signature__")
        import inspect

        params = [inspect.Parameter(f.name, inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                    default=f.default if f.default is not _MISSING else (
                                        inspect.Parameter.empty if f.default_factory is _MISSING
                                        else dataclasses._HAS_DEFAULT_FACTORY),  # type: ignore[attr-defined]
                                    annotation=f.type)
                  for f in dataclasses.fields(owner) if f.init]
        return inspect.Signature(params, return_annotation=None)


def frozen(cls: T | None = None, /, *, eq: bool = True) -> T | Callable[[T], T]:
    """``@dataclass(frozen=True[, eq=False])`` without compiling its methods.

    Parameters
    ----------
    cls : type
        The class (used bare, ``@frozen``, or called, ``@frozen(eq=False)``).
    eq : bool, optional
        Field-wise ``__eq__`` and ``__hash__`` (default), or identity.

    Returns
    -------
    type
        The class, made a dataclass, with the generic methods of this module.

    Examples
    --------
    >>> @frozen
    ... class Point:
    ...     x: float
    ...     y: float = 0.0
    >>> Point(1.0)
    Point(x=1.0, y=0.0)
    >>> Point(1.0) == Point(1.0, 0.0), dataclasses.replace(Point(1.0), y=2.0)
    (True, Point(x=1.0, y=2.0))
    """

    def wrap(cls: T) -> T:
        if "__slots__" in cls.__dict__ or any(k in cls.__dict__ for k in ("__init__", "__setattr__", "__delattr__")):
            raise TypeError(f"{cls.__qualname__}: a record defines no __slots__, __init__, __setattr__ or __delattr__")
        # the signature first: a class without a docstring gets "Name(fields)" from it, not from parsing
        # object.__init__'s text signature; then the dataclass with nothing to generate (fields,
        # __match_args__, __dataclass_fields__, and no exec)
        cls.__signature__ = _Signature()
        cls = dataclasses.dataclass(cls, init=False, repr=False, eq=False, frozen=False)
        fields = dataclasses.fields(cls)
        # InitVar pseudo-fields and keyword-only fields would need the generated __init__'s rules
        if any(f._field_type is not dataclasses._FIELD for f in cls.__dataclass_fields__.values()  # type: ignore
               if f._field_type is not dataclasses._FIELD_CLASSVAR) or any(f.kw_only for f in fields):  # type: ignore
            raise TypeError(f"{cls.__qualname__}: a record has no InitVar or keyword-only fields")
        spec = tuple((f.name, f.default, f.default_factory) for f in fields if f.init)
        seen_default = False
        for name, default, factory in spec:  # the rule the dataclass's generated __init__ enforces
            if default is not _MISSING or factory is not _MISSING:
                seen_default = True
            elif seen_default:
                raise TypeError(f"non-default argument {name!r} follows default argument")
        cls.__record_init__ = spec
        cls.__record_fixed__ = tuple((f.name, f.default, f.default_factory) for f in fields
                                     if not f.init and (f.default is not _MISSING or f.default_factory is not _MISSING))
        cls.__record_post_init__ = hasattr(cls, "__post_init__")
        cls.__record_repr__ = tuple(f.name for f in fields if f.repr)
        cls.__init__ = _init
        if "__repr__" not in cls.__dict__:
            cls.__repr__ = _repr
        cls.__setattr__ = _setattr
        cls.__delattr__ = _delattr
        if eq:  # a class's own __eq__ / __hash__ are kept, as the dataclass keeps them
            cls.__record_compare__ = tuple(f.name for f in fields if f.compare)
            cls.__record_hash__ = tuple(f.name for f in fields if (f.compare if f.hash is None else f.hash))
            own_hash = cls.__dict__.get("__hash__", _MISSING)
            if own_hash is _MISSING or (own_hash is None and "__eq__" in cls.__dict__):  # else: explicit
                cls.__hash__ = _hash
            if "__eq__" not in cls.__dict__:
                cls.__eq__ = _eq
        return cls

    return wrap if cls is None else wrap(cls)
