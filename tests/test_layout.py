"""Package layout and import-direction rules of ``rfob_cli``.

The tests read every ``.py`` file under ``rfob_cli/`` with :mod:`ast` (nothing
is imported, so they are fast and import-time side effects cannot hide
anything) and enforce this layout::

    rfob_cli/
      __init__.py      lazy public API (PEP 562 __getattr__)
      __main__.py      imports rfob_cli.cli only
      errors.py        the exception tree; imports no rfob_cli module
      records.py       the frozen result records (@frozen); imports no rfob_cli module
      io/ numerics/    layer 1 (they must not import each other)
      loop/            layer 2
      synthesis/       layer 3 (Sec. IV; not "design", which would shadow rfob_cli.design)
      analysis/        layer 4
      simulation/      layer 5 (kernel.py is the only user of ctypes, distributed.py of dask)
      export/          layer 5 (the controller to flash; beside simulation, not above it)
      identification/  layer 6
      adaptive/        layer 7
      plots/           layer 8 (the only user of matplotlib)
      report/          layer 9 (the design report: gathers the results, formats them with the plots)
      cli/             layer 10 (the only user of typer and rich)
      schemas/         JSON Schema files (data only: no .py needed)

Every import counts: module level, inside functions (lazy imports), under
``if TYPE_CHECKING:``, and ``importlib.import_module("literal")`` /
``__import__("literal")`` calls.  The one exception is the laziness rule of
``__init__.py``, which ignores ``if TYPE_CHECKING:`` blocks (they never run).

Each rule is a plain function ``check_*(root) -> list[str]`` that takes the
package directory and returns one line per violation (``file:line: import --
reason``).  The ``test_*`` functions at the top run the rules on the real
package; the self-tests at the bottom run them on throwaway fake trees, so no
rule can pass vacuously.
"""

from __future__ import annotations

import ast
import textwrap
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

PACKAGE_ROOT = Path(__file__).resolve().parents[1] / "rfob_cli"

# Layer of each top-level member of the package, lowest first.  A module may
# import modules of its own subpackage freely, and otherwise only modules of a
# strictly lower layer (io and numerics share layer 1, so they cannot import
# each other).  schemas/ is data only: it sits at the bottom with errors.
LAYERS: dict[str, int] = {
    "errors": 0,
    "records": 0,
    "schemas": 0,
    "io": 1,
    "numerics": 1,
    "loop": 2,
    "synthesis": 3,
    "analysis": 4,
    "simulation": 5,
    "export": 5,
    "identification": 6,
    "adaptive": 7,
    "plots": 8,
    "report": 9,
    "cli": 10,
}
DATA_ONLY = frozenset({"schemas"})  # subpackages that need no __init__.py
# The subpackage directories, in the order of the layout (schemas/ last).
SUBPACKAGES = tuple(
    sorted((name for name in LAYERS if name not in ("errors", "records")),
           key=lambda name: (name in DATA_ONLY, LAYERS[name]))
)
TOP_FILES = ("__init__.py", "__main__.py", "errors.py", "records.py")

# Besides the top-level package itself (the public API), the CLI may import
# only these members of the package.
CLI_MAY_IMPORT = ("errors", "io", "plots", "cli")

# Libraries confined to one place: (module path relative to the package,
# whether the importer must be exactly that module rather than inside it).
CONFINED: dict[str, tuple[tuple[tuple[str, ...], ...], bool]] = {
    "typer": ((("cli",),), False),
    "rich": ((("cli",),), False),
    "matplotlib": ((("plots",),), False),
    # the loaders of the two compiled kernels: the simulation's and the design evaluation's
    "ctypes": ((("simulation", "kernel"), ("numerics", "native")), True),
    # the extra 'distributed': imported only by --scheduler's module
    "dask": ((("simulation", "distributed"),), True),
    "distributed": ((("simulation", "distributed"),), True),
}

# Group names of the two top files (every other module's group is the first
# component after the package name: "errors", "loop", ...).
TOP = ""  # rfob_cli/__init__.py
MAIN = "__main__"  # rfob_cli/__main__.py


# ---------------------------------------------------------------- reading the tree


@dataclass(frozen=True)
class Import:
    """One import statement (or one name of ``import a, b``) of a file.

    Attributes
    ----------
    lineno : int
        Line of the statement.
    target : str or None
        Absolute module imported (``from X import ...``: ``X``); None for a
        relative import that climbs out of the package.
    names : tuple of str
        Names of a ``from`` import; empty otherwise.
    text : str
        The statement as source text, for messages.
    lazy : bool
        Inside a function (runs on call, not at import).
    type_only : bool
        Under ``if TYPE_CHECKING:``.
    relative : bool
        A relative (``from .x import y``) import.
    """

    lineno: int
    target: str | None
    names: tuple[str, ...]
    text: str
    lazy: bool
    type_only: bool
    relative: bool


@dataclass
class SourceFile:
    """One parsed ``.py`` file of the package."""

    path: Path
    rel: str  # path shown in messages, e.g. "rfob_cli/loop/core.py"
    name: str  # dotted module name, e.g. "rfob_cli.loop.core"
    is_package: bool  # an __init__.py
    tree: ast.Module
    imports: list[Import] = field(default_factory=list)
    # local name -> rfob_cli-or-other module it is bound to by an import
    aliases: dict[str, str] = field(default_factory=dict)

    @property
    def package(self) -> str:
        """Package that relative imports of this file start from."""
        return self.name if self.is_package else self.name.rpartition(".")[0]


@dataclass
class Tree:
    """Every ``.py`` file under a package directory, parsed."""

    root: Path
    files: list[SourceFile]
    modules: frozenset[str]  # dotted names of every module and package

    @property
    def pkg(self) -> str:
        """Name of the top-level package (the directory name)."""
        return self.root.name

    def group(self, module: str) -> str | None:
        """Top-level member of the package ``module`` belongs to.

        ``"loop"`` for ``rfob_cli.loop.core``, :data:`TOP` for ``rfob_cli``
        itself, :data:`MAIN` for ``rfob_cli.__main__``; None outside the
        package.
        """
        parts = module.split(".")
        if parts[0] != self.pkg:
            return None
        return TOP if len(parts) == 1 else parts[1]

    def label(self, group: str) -> str:
        """Dotted name of a group, for messages."""
        return self.pkg if group == TOP else f"{self.pkg}.{group}"

    def file(self, path: Path) -> SourceFile | None:
        """The parsed file at ``path``, or None."""
        return next((src for src in self.files if src.path == path), None)

    def edges(self, imp: Import) -> list[tuple[str, str | None]]:
        """Modules an import depends on, as ``(module, name)`` pairs.

        ``from P import n`` depends on the submodule ``P.n`` when that exists
        in the tree (then ``name`` is None), otherwise on ``P`` (then ``name``
        is ``n``).
        """
        if imp.target is None:
            return []
        if not imp.names:
            return [(imp.target, None)]
        out: list[tuple[str, str | None]] = []
        for name in imp.names:
            sub = f"{imp.target}.{name}"
            out.append((sub, None) if sub in self.modules else (imp.target, name))
        return out

    def module_attributes(self, src: SourceFile) -> Iterator[tuple[ast.Attribute, str]]:
        """Attribute accesses ``alias.attr`` on modules of the tree.

        Best effort: aliases are bound by the file's imports (``import a.b as
        m``, ``from a import b``, and ``import a.b`` binding ``a``), scopes
        are ignored.  Yields the node and the dotted module accessed.
        """
        for node in ast.walk(src.tree):
            if not isinstance(node, ast.Attribute):
                continue
            dotted = _dotted(node.value)
            if dotted and dotted[0] in src.aliases:
                module = ".".join([src.aliases[dotted[0]], *dotted[1:]])
                if module in self.modules:
                    yield node, module

    def top_all(self) -> set[str] | None:
        """Names of the top-level ``__all__`` if it is a literal, else None."""
        src = self.file(self.root / "__init__.py")
        if src is None:
            return None
        names: set[str] = set()
        found = False
        for stmt in _module_level(src.tree.body):
            value = _all_assignment(stmt)
            if value is None:
                continue
            try:
                names.update(ast.literal_eval(value))
            except (ValueError, TypeError, SyntaxError):
                return None
            found = True
        return names if found else None


def _resolve(name: str, level: int, package: str) -> str | None:
    """Absolute module of a relative import (the algorithm of importlib).

    Parameters
    ----------
    name : str
        Module after the dots (``"loop"`` in ``from ..loop import x``), or "".
    level : int
        Number of leading dots; 0 for an absolute import.
    package : str
        Package of the importing file.

    Returns
    -------
    str or None
        The absolute module, or None if the import climbs out of the package.
    """
    if level == 0:
        return name
    bits = package.split(".") if package else []
    if level > len(bits):
        return None
    base = ".".join(bits[: len(bits) - level + 1])
    return f"{base}.{name}" if name else base


def _is_dunder(name: str) -> bool:
    return len(name) > 4 and name.startswith("__") and name.endswith("__")


def _is_private(name: str) -> bool:
    """A leading underscore that is not a dunder (``__version__`` is public)."""
    return name.startswith("_") and not _is_dunder(name)


def _is_type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _dotted(node: ast.expr) -> list[str] | None:
    """``["a", "b", "c"]`` for the expression ``a.b.c``; None otherwise."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return parts[::-1]
    return None


def _module_level(body: Iterable[ast.stmt]) -> Iterator[ast.stmt]:
    """Statements that run at import: not inside a function or class body."""
    for stmt in body:
        yield stmt
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            continue
        for attr in ("body", "orelse", "finalbody"):
            yield from _module_level(getattr(stmt, attr, []))
        for handler in getattr(stmt, "handlers", []):
            yield from _module_level(handler.body)


def _all_assignment(stmt: ast.stmt) -> ast.expr | None:
    """Value assigned to ``__all__`` by ``stmt``, or None."""
    if isinstance(stmt, ast.Assign):
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in stmt.targets):
            return stmt.value
    elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None:
        if isinstance(stmt.target, ast.Name) and stmt.target.id == "__all__":
            return stmt.value
    return None


class _ImportCollector(ast.NodeVisitor):
    """Collects the imports and module aliases of one file."""

    def __init__(self, src: SourceFile, modules: frozenset[str]) -> None:
        self.src = src
        self.modules = modules
        self.functions = 0  # depth of enclosing function bodies
        self.type_only = 0  # depth of enclosing `if TYPE_CHECKING:` bodies

    def add(self, node: ast.AST, target: str | None, names: Iterable[str] = (), relative: bool = False) -> None:
        self.src.imports.append(
            Import(
                lineno=node.lineno,
                target=target,
                names=tuple(names),
                text=ast.unparse(node),
                lazy=self.functions > 0,
                type_only=self.type_only > 0,
                relative=relative,
            )
        )

    # Decorators, defaults and annotations run when the function is defined
    # (at import); only the body is lazy.
    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        for expr in node.decorator_list:
            self.visit(expr)
        self.visit(node.args)
        if node.returns is not None:
            self.visit(node.returns)
        self.functions += 1
        for stmt in node.body:
            self.visit(stmt)
        self.functions -= 1

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_Lambda(self, node: ast.Lambda) -> None:
        self.visit(node.args)
        self.functions += 1
        self.visit(node.body)
        self.functions -= 1

    def visit_If(self, node: ast.If) -> None:
        if not _is_type_checking(node.test):
            self.generic_visit(node)
            return
        self.type_only += 1
        for stmt in node.body:
            self.visit(stmt)
        self.type_only -= 1
        for stmt in node.orelse:
            self.visit(stmt)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.add(node, alias.name)
            if alias.asname:
                self.src.aliases[alias.asname] = alias.name
            else:  # `import a.b.c` binds `a`
                first = alias.name.partition(".")[0]
                self.src.aliases[first] = first

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        target = _resolve(node.module or "", node.level, self.src.package)
        self.add(node, target, (a.name for a in node.names), relative=node.level > 0)
        if target is not None:
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in self.modules:  # `from a import b` where a.b is a module
                    self.src.aliases[alias.asname or alias.name] = sub

    def visit_Call(self, node: ast.Call) -> None:
        """``importlib.import_module("x")``, ``import_module(...)``, ``__import__("x")``."""
        self.generic_visit(node)
        func = node.func
        dynamic = (isinstance(func, ast.Name) and func.id in ("__import__", "import_module")) or (
            isinstance(func, ast.Attribute)
            and func.attr == "import_module"
            and isinstance(func.value, ast.Name)
            and func.value.id == "importlib"
        )
        if not dynamic or not node.args:
            return
        first = node.args[0]
        if not (isinstance(first, ast.Constant) and isinstance(first.value, str)):
            return  # a computed name: cannot be followed statically
        name = first.value
        if not name.startswith("."):
            self.add(node, name)
            return
        if isinstance(func, ast.Name) and func.id == "__import__":
            return
        package_node = node.args[1] if len(node.args) > 1 else None
        for kw in node.keywords:
            if kw.arg == "package":
                package_node = kw.value
        package = self.static_str(package_node)
        if package is not None:
            level = len(name) - len(name.lstrip("."))
            self.add(node, _resolve(name[level:], level, package), relative=True)

    def static_str(self, node: ast.expr | None) -> str | None:
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            return node.value
        if isinstance(node, ast.Name) and node.id == "__package__":
            return self.src.package
        if isinstance(node, ast.Name) and node.id == "__name__":
            return self.src.name
        return None


def load_tree(root: Path) -> Tree:
    """Parse every ``.py`` file under the package directory ``root``.

    Parameters
    ----------
    root : Path
        The package directory (its name is the package name).

    Returns
    -------
    Tree
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"package directory {root} does not exist")
    files: list[SourceFile] = []
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        is_package = parts[-1] == "__init__"
        files.append(
            SourceFile(
                path=path,
                rel=path.relative_to(root.parent).as_posix(),
                name=".".join(parts[:-1] if is_package else parts),
                is_package=is_package,
                tree=ast.parse(path.read_bytes(), filename=str(path)),
            )
        )
    modules = frozenset(src.name for src in files)
    for src in files:
        _ImportCollector(src, modules).visit(src.tree)
    return Tree(root=root, files=files, modules=modules)


def _where(src: SourceFile, lineno: int, text: str, reason: str) -> str:
    return f"{src.rel}:{lineno}: {text}  -- {reason}"


def _unique(lines: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(lines))


# ---------------------------------------------------------------- the rules


def check_no_stray_modules(root: Path) -> list[str]:
    """Rule 1: every ``.py`` file is a top file or inside a listed subpackage.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per stray file.
    """
    tree = load_tree(root)
    out = []
    for src in tree.files:
        parts = src.path.relative_to(tree.root).parts
        if len(parts) == 1 and parts[0] in TOP_FILES:
            continue
        if len(parts) > 1 and parts[0] in SUBPACKAGES:
            continue
        if len(parts) == 1:
            out.append(f"{src.rel}: stray top-level module (only {', '.join(TOP_FILES)} live at the top)")
        else:
            out.append(f"{src.rel}: {parts[0]}/ is not one of the subpackages {', '.join(SUBPACKAGES)}")
    return out


def _layer_violation(tree: Tree, importer: str, module: str, name: str | None) -> str | None:
    """Why a module of group ``importer`` may not depend on ``module``, or None."""
    target = tree.group(module)
    if target is None or target == importer:
        return None
    if target == TOP:
        if name is not None and _is_dunder(name):  # from rfob_cli import __version__
            return None
        if importer == "cli":  # the CLI uses the public API
            return None
        return (
            f"{importer} (layer {LAYERS[importer]}) imports the public API {tree.pkg}, which sits above "
            "every layer: import from the defining subpackage instead"
        )
    if target not in LAYERS:
        return f"{module} is not in the layer table (a module outside the layout)"
    mine, theirs = LAYERS[importer], LAYERS[target]
    if theirs < mine:
        return None
    if theirs == mine:
        return f"{importer} and {target} share layer {mine} and must not import each other"
    return f"{importer} (layer {mine}) imports {target} (layer {theirs}): imports run downward only"


def check_imports_run_downward(root: Path) -> list[str]:
    """Rule 2: a module imports only its own subpackage and lower layers.

    ``__init__.py`` and ``__main__.py`` are exempt (they are the top); files
    outside the layout are left to rule 1.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import.
    """
    tree = load_tree(root)
    out = []
    for src in tree.files:
        importer = tree.group(src.name)
        if importer in (TOP, MAIN) or importer not in LAYERS:
            continue
        for imp in src.imports:
            if imp.target is None:
                out.append(_where(src, imp.lineno, imp.text, "relative import beyond the top-level package"))
                continue
            for module, name in tree.edges(imp):
                reason = _layer_violation(tree, importer, module, name)
                if reason:
                    out.append(_where(src, imp.lineno, imp.text, reason))
    return _unique(out)


def check_private_names(root: Path) -> list[str]:
    """Rule 3: private names and modules are used only in their own subpackage.

    Flags ``from rfob_cli.x import _y``, imports of a module path with a
    private component (``rfob_cli.x._y``) and, best effort, attribute access
    ``m._y`` on an imported module ``m`` -- each when the owner is another
    top-level subpackage than the importer's.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import or attribute access.
    """
    tree = load_tree(root)
    out = []
    for src in tree.files:
        importer = tree.group(src.name)
        for imp in src.imports:
            owner = tree.group(imp.target) if imp.target else None
            if owner is None or owner == importer:
                continue
            if any(_is_private(part) for part in imp.target.split(".")[1:]):
                out.append(
                    _where(src, imp.lineno, imp.text, f"private module {imp.target} of {tree.label(owner)}")
                )
            private = [name for name in imp.names if _is_private(name)]
            if private:
                out.append(
                    _where(src, imp.lineno, imp.text, f"private name {', '.join(private)} of {tree.label(owner)}")
                )
        for node, module in tree.module_attributes(src):
            owner = tree.group(module)
            if _is_private(node.attr) and owner != importer:
                out.append(
                    _where(
                        src,
                        node.lineno,
                        ast.unparse(node),
                        f"private attribute {node.attr} of {module} ({tree.label(owner)})",
                    )
                )
    return _unique(out)


def check_third_party_confinement(root: Path) -> list[str]:
    """Rule 4: typer and rich only in cli/, matplotlib only in plots/, ctypes only in simulation/kernel.py.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import.
    """
    tree = load_tree(root)
    out = []
    for src in tree.files:
        place = tuple(src.name.split(".")[1:])  # ("cli", "app") for rfob_cli.cli.app
        for imp in src.imports:
            if imp.relative or not imp.target:
                continue
            library = imp.target.partition(".")[0]
            if library not in CONFINED:
                continue
            homes, exact = CONFINED[library]
            if any((place == allowed) if exact else (place[: len(allowed)] == allowed) for allowed in homes):
                continue
            home = " or ".join(f"{tree.pkg}/{'/'.join(allowed)}" + (".py" if exact else "/") for allowed in homes)
            out.append(_where(src, imp.lineno, imp.text, f"{library} may be imported only in {home}"))
    return out


def check_cli_uses_public_api(root: Path) -> list[str]:
    """Rule 5: the CLI imports only ``rfob_cli``, ``errors``, ``io``, ``plots`` and ``cli``.

    ``from rfob_cli import X`` is the public API and allowed, unless ``X`` is
    a subpackage outside that list and not in a literal top-level
    ``__all__`` (then it is the subpackage, not a public name); the same holds
    for attribute access ``rfob_cli.X`` after ``import rfob_cli``.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import or attribute access.
    """
    tree = load_tree(root)
    public = tree.top_all()

    def hidden_subpackage(name: str) -> bool:
        return (
            f"{tree.pkg}.{name}" in tree.modules
            and name not in CLI_MAY_IMPORT
            and public is not None
            and name not in public
        )

    allowed = ", ".join([tree.pkg] + [f"{tree.pkg}.{name}" for name in CLI_MAY_IMPORT])
    out = []
    for src in tree.files:
        if tree.group(src.name) != "cli":
            continue
        for imp in src.imports:
            group = tree.group(imp.target) if imp.target else None
            if group is None:
                continue
            if group == TOP:
                for name in imp.names:
                    if hidden_subpackage(name):
                        out.append(
                            _where(
                                src,
                                imp.lineno,
                                imp.text,
                                f"{name} is the subpackage {tree.pkg}.{name}, not a public name "
                                f"(not in {tree.pkg}.__all__)",
                            )
                        )
            elif group not in CLI_MAY_IMPORT:
                out.append(
                    _where(src, imp.lineno, imp.text, f"the CLI may import only {allowed}: use the public API")
                )
        for node, module in tree.module_attributes(src):
            if module == tree.pkg and hidden_subpackage(node.attr):
                out.append(
                    _where(
                        src,
                        node.lineno,
                        ast.unparse(node),
                        f"{node.attr} is the subpackage {tree.pkg}.{node.attr}, not a public name",
                    )
                )
    return _unique(out)


def check_subpackages_define_all(root: Path) -> list[str]:
    """Rule 6: every subpackage (but schemas/) has an ``__init__.py`` defining ``__all__``.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per missing subpackage, ``__init__.py`` or ``__all__``.
    """
    tree = load_tree(root)
    out = []
    for name in SUBPACKAGES:
        if name in DATA_ONLY:
            continue
        where = f"{tree.pkg}/{name}/"
        src = tree.file(tree.root / name / "__init__.py")
        if not (tree.root / name).is_dir():
            out.append(f"{where}: missing subpackage")
        elif src is None:
            out.append(f"{where}__init__.py: missing")
        elif not any(_all_assignment(stmt) is not None for stmt in _module_level(src.tree.body)):
            out.append(f"{src.rel}: defines no module-level __all__")
    return out


def check_main_imports_only_cli(root: Path) -> list[str]:
    """``__main__.py`` imports no module of the package but ``rfob_cli.cli``.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import (or a missing ``__main__.py``).
    """
    tree = load_tree(root)
    src = tree.file(tree.root / "__main__.py")
    if src is None:
        return [f"{tree.pkg}/__main__.py: missing"]
    out = []
    for imp in src.imports:
        for module, _ in tree.edges(imp):
            if tree.group(module) not in (None, "cli"):
                out.append(_where(src, imp.lineno, imp.text, f"__main__ may import only {tree.pkg}.cli"))
    return _unique(out)


def check_init_is_lazy(root: Path) -> list[str]:
    """``__init__.py`` is a lazy public API.

    It defines a module-level ``__getattr__`` (PEP 562), and imports no
    subpackage at module level (only inside functions; ``rfob_cli.errors`` and
    ``if TYPE_CHECKING:`` blocks excepted).  That it imports no typer, rich or
    matplotlib is rule 4.

    Parameters
    ----------
    root : Path
        The package directory.

    Returns
    -------
    list of str
        One line per offending import (or a missing ``__getattr__``).
    """
    tree = load_tree(root)
    src = tree.file(tree.root / "__init__.py")
    if src is None:
        return [f"{tree.pkg}/__init__.py: missing"]
    out = []
    if not any(
        isinstance(stmt, ast.FunctionDef) and stmt.name == "__getattr__" for stmt in _module_level(src.tree.body)
    ):
        out.append(f"{src.rel}: defines no module-level __getattr__ (PEP 562 lazy public API)")
    for imp in src.imports:
        if imp.lazy or imp.type_only:
            continue
        for module, _ in tree.edges(imp):
            if tree.group(module) not in (None, "errors"):
                out.append(
                    _where(src, imp.lineno, imp.text, f"module-level import of {module}: import it inside a function")
                )
    return _unique(out)


CHECKERS: tuple[Callable[[Path], list[str]], ...] = (
    check_no_stray_modules,
    check_imports_run_downward,
    check_private_names,
    check_third_party_confinement,
    check_cli_uses_public_api,
    check_subpackages_define_all,
    check_main_imports_only_cli,
    check_init_is_lazy,
)


# ---------------------------------------------------------------- the tests


def _assert_none(violations: list[str], rule: str) -> None:
    assert not violations, f"{rule}: {len(violations)} violation(s)\n" + "\n".join(f"  {v}" for v in violations)


def test_every_module_belongs_to_the_layout():
    _assert_none(check_no_stray_modules(PACKAGE_ROOT), "files outside the layout")


def test_imports_run_downward():
    _assert_none(check_imports_run_downward(PACKAGE_ROOT), "imports against the layer order")


def test_private_names_stay_in_their_subpackage():
    _assert_none(check_private_names(PACKAGE_ROOT), "private names used outside their subpackage")


def test_third_party_libraries_are_confined():
    _assert_none(check_third_party_confinement(PACKAGE_ROOT), "confined libraries imported elsewhere")


def test_cli_uses_only_the_public_api():
    _assert_none(check_cli_uses_public_api(PACKAGE_ROOT), "CLI imports beyond the public API")


def test_subpackages_define_all():
    _assert_none(check_subpackages_define_all(PACKAGE_ROOT), "subpackages without __init__.py / __all__")


def test_main_imports_only_cli():
    _assert_none(check_main_imports_only_cli(PACKAGE_ROOT), "__main__.py imports")


def test_init_is_lazy():
    _assert_none(check_init_is_lazy(PACKAGE_ROOT), "eager rfob_cli/__init__.py")


# ---------------------------------------------------------------- self-tests of the checker

# A fake package that obeys every rule, and exercises the near misses a
# careless checker would flag: relative and lazy imports, private names used
# inside their own subpackage, dunders, TYPE_CHECKING imports in __init__,
# `from rfob_cli import design` (a public name that is also a subpackage).
CLEAN_TREE: dict[str, str] = {
    rel: textwrap.dedent(text).lstrip()
    for rel, text in {
        "__init__.py": """
            from typing import TYPE_CHECKING
            from rfob_cli.errors import RfobError
            if TYPE_CHECKING:
                from rfob_cli.loop import Loop
            __version__ = "0"
            __all__ = ["RfobError", "Loop", "design"]
            def __getattr__(name):
                if name == "Loop":
                    from rfob_cli.loop import Loop
                    return Loop
                if name == "design":
                    from .design import design
                    return design
                raise AttributeError(name)
            """,
        "__main__.py": """
            import sys
            from rfob_cli.cli import main
            sys.exit(main())
            """,
        "errors.py": """
            class RfobError(Exception):
                pass
            """,
        "io/__init__.py": """
            from .files import atomic_write
            __all__ = ["atomic_write"]
            """,
        "io/files.py": """
            import os
            from rfob_cli.errors import RfobError
            def atomic_write(path):
                return os.fspath(path)
            """,
        "numerics/__init__.py": """
            __all__: list[str] = []
            """,
        "numerics/cubic.py": """
            import math
            from ..errors import RfobError
            def real_roots():
                return [math.pi]
            """,
        "loop/__init__.py": """
            from .core import Loop
            __all__ = ["Loop"]
            """,
        "loop/core.py": """
            from typing import TYPE_CHECKING
            from rfob_cli.numerics import cubic
            from rfob_cli.numerics.cubic import real_roots
            from . import _poly
            from ._poly import _coefficients
            if TYPE_CHECKING:
                from rfob_cli.io.files import atomic_write
            class Loop:
                roots = cubic.real_roots
            """,
        "loop/_poly.py": """
            def _coefficients():
                return []
            """,
        "synthesis/__init__.py": """
            from .rules import design
            __all__ = ["design"]
            """,
        "synthesis/rules.py": """
            import importlib
            from rfob_cli import __version__
            from ..loop import Loop
            def design():
                import rfob_cli.numerics.cubic as c
                importlib.import_module("rfob_cli.loop")
                return c.__name__, c.real_roots()
            """,
        "analysis/__init__.py": """
            __all__ = []
            """,
        "analysis/check.py": """
            from rfob_cli.synthesis import design
            """,
        "simulation/__init__.py": """
            from .run import run
            __all__ = ["run"]
            """,
        "simulation/kernel.py": """
            import ctypes
            _lib = None
            """,
        "simulation/_twin.py": """
            def step():
                return 0
            """,
        "simulation/run.py": """
            from rfob_cli.simulation import kernel, _twin
            from rfob_cli.simulation.kernel import _lib
            from ._twin import step
            def run():
                return kernel._lib, _twin.step()
            """,
        "export/__init__.py": """
            __all__ = []
            """,
        "export/controller.py": """
            from rfob_cli.analysis import check
            """,
        "identification/__init__.py": """
            __all__ = []
            """,
        "identification/rls.py": """
            from rfob_cli.simulation import run
            """,
        "adaptive/__init__.py": """
            __all__ = []
            """,
        "adaptive/engine.py": """
            from rfob_cli.identification import rls
            import rfob_cli.simulation.kernel as k
            DOC = k.__doc__
            """,
        "plots/__init__.py": """
            __all__ = ["pyplot"]
            """,
        "plots/base.py": """
            def pyplot():
                import matplotlib
                matplotlib.use("Agg")
                import matplotlib.pyplot as plt
                return plt
            """,
        "report/__init__.py": """
            __all__ = []
            """,
        "report/page.py": """
            from rfob_cli.plots.base import pyplot
            from rfob_cli.analysis import check
            """,
        "cli/__init__.py": """
            from .app import main
            __all__ = ["main"]
            """,
        "cli/app.py": """
            import typer
            from rich.console import Console
            import rfob_cli
            from rfob_cli import Loop, design, errors
            from rfob_cli.io import atomic_write
            from rfob_cli.plots.base import pyplot
            from . import render
            from ..errors import RfobError
            def main():
                return rfob_cli.Loop, rfob_cli.io.atomic_write, rfob_cli.__version__
            """,
        "cli/render.py": """
            from rich.table import Table
            """,
        "schemas/loop.schema.json": "{}\n",
    }.items()
}


def _build(parent: Path, changes: dict[str, str | None]) -> Path:
    """Write the clean fake tree with ``changes`` (None deletes a file) under ``parent``."""
    root = parent / "rfob_cli"
    for rel, text in {**CLEAN_TREE, **changes}.items():
        if text is None:
            continue
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def _plus(rel: str, extra: str) -> dict[str, str]:
    """``rel`` of the clean tree with ``extra`` appended."""
    return {rel: CLEAN_TREE[rel] + textwrap.dedent(extra).lstrip()}


# (checker, changes to the clean tree, substrings of the single expected violation)
VIOLATIONS = [
    # rule 1
    pytest.param(check_no_stray_modules, {"validation.py": ""}, ["rfob_cli/validation.py", "stray"], id="1-stray-top"),
    pytest.param(check_no_stray_modules, {"misc/__init__.py": ""}, ["rfob_cli/misc/__init__.py"], id="1-unknown-dir"),
    # rule 2
    pytest.param(
        check_imports_run_downward,
        _plus("loop/core.py", "from rfob_cli.synthesis import design\n"),
        ["rfob_cli/loop/core.py:10:", "from rfob_cli.synthesis import design", "loop (layer 2) imports synthesis (layer 3)"],
        id="2-upward",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("numerics/cubic.py", "def f():\n    from ..io import files\n"),
        ["rfob_cli/numerics/cubic.py:6:", "from ..io import files", "share layer 1"],
        id="2-lazy-relative-io-numerics",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("errors.py", "from rfob_cli.io.files import atomic_write\n"),
        ["rfob_cli/errors.py", "errors (layer 0) imports io (layer 1)"],
        id="2-errors-imports",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("loop/core.py", "if TYPE_CHECKING:\n    from rfob_cli.simulation import run\n"),
        ["rfob_cli/loop/core.py:11:", "imports simulation"],
        id="2-type-checking-counts",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("synthesis/rules.py", "from rfob_cli import Loop\n"),
        ["from rfob_cli import Loop", "public API"],
        id="2-top-api-from-layer",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("analysis/check.py", "from rfob_cli.validation import limited\n"),
        ["rfob_cli.validation is not in the layer table"],
        id="2-module-outside-layout",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("plots/base.py", "from ... import x\n"),
        ["beyond the top-level package"],
        id="2-relative-beyond-top",
    ),
    pytest.param(
        check_imports_run_downward,
        _plus("synthesis/rules.py", "def g():\n    importlib.import_module('rfob_cli.plots.base')\n"),
        ["importlib.import_module('rfob_cli.plots.base')", "imports plots"],
        id="2-dynamic-import",
    ),
    # rule 3
    pytest.param(
        check_private_names,
        _plus("adaptive/engine.py", "from rfob_cli.simulation.kernel import _lib\n"),
        ["rfob_cli/adaptive/engine.py:4:", "private name _lib of rfob_cli.simulation"],
        id="3-private-name",
    ),
    pytest.param(
        check_private_names,
        _plus("adaptive/engine.py", "import rfob_cli.simulation._twin as twin\n"),
        ["private module rfob_cli.simulation._twin"],
        id="3-private-module",
    ),
    pytest.param(
        check_private_names,
        _plus("adaptive/engine.py", "LIB = k._lib\n"),
        ["rfob_cli/adaptive/engine.py:4:", "k._lib", "private attribute _lib of rfob_cli.simulation.kernel"],
        id="3-attribute-of-alias",
    ),
    pytest.param(
        check_private_names,
        _plus("identification/rls.py", "from rfob_cli.simulation import kernel\nLIB = kernel._lib\n"),
        ["kernel._lib", "private attribute"],
        id="3-attribute-of-from-import",
    ),
    pytest.param(
        check_private_names,
        _plus("analysis/check.py", "import rfob_cli.simulation.kernel\nLIB = rfob_cli.simulation.kernel._lib\n"),
        ["rfob_cli.simulation.kernel._lib", "private attribute"],
        id="3-attribute-of-dotted-import",
    ),
    # rule 4
    pytest.param(
        check_third_party_confinement,
        _plus("loop/core.py", "def draw():\n    import matplotlib.pyplot as plt\n"),
        ["rfob_cli/loop/core.py:11:", "matplotlib may be imported only in rfob_cli/plots/"],
        id="4-matplotlib-lazy",
    ),
    pytest.param(
        check_third_party_confinement,
        _plus("plots/base.py", "import typer\n"),
        ["typer may be imported only in rfob_cli/cli/"],
        id="4-typer",
    ),
    pytest.param(
        check_third_party_confinement,
        _plus("__init__.py", "from rich.console import Console\n"),
        ["rfob_cli/__init__.py", "rich may be imported only in rfob_cli/cli/"],
        id="4-rich-in-init",
    ),
    pytest.param(
        check_third_party_confinement,
        _plus("simulation/run.py", "from ctypes import c_double\n"),
        ["rfob_cli/simulation/run.py", "ctypes may be imported only in rfob_cli/simulation/kernel.py"],
        id="4-ctypes",
    ),
    pytest.param(
        check_third_party_confinement,
        _plus("synthesis/rules.py", "def h():\n    importlib.import_module('matplotlib')\n"),
        ["importlib.import_module('matplotlib')", "matplotlib"],
        id="4-dynamic-import",
    ),
    # rule 5
    pytest.param(
        check_cli_uses_public_api,
        _plus("cli/app.py", "from rfob_cli.loop import Loop\n"),
        ["rfob_cli/cli/app.py:11:", "from rfob_cli.loop import Loop", "public API"],
        id="5-subpackage",
    ),
    pytest.param(
        check_cli_uses_public_api,
        _plus("cli/render.py", "def show():\n    from ..simulation.run import run\n"),
        ["rfob_cli/cli/render.py:3:", "from ..simulation.run import run"],
        id="5-lazy-relative",
    ),
    pytest.param(
        check_cli_uses_public_api,
        _plus("cli/app.py", "from rfob_cli import simulation\n"),
        ["simulation is the subpackage rfob_cli.simulation"],
        id="5-subpackage-via-top",
    ),
    pytest.param(
        check_cli_uses_public_api,
        _plus("cli/app.py", "RUN = rfob_cli.simulation.run\n"),
        ["rfob_cli.simulation", "not a public name"],
        id="5-attribute-of-top",
    ),
    # rule 6
    pytest.param(
        check_subpackages_define_all,
        {"analysis/__init__.py": '"""No __all__ here."""\n'},
        ["rfob_cli/analysis/__init__.py: defines no module-level __all__"],
        id="6-no-all",
    ),
    pytest.param(
        check_subpackages_define_all,
        {"adaptive/__init__.py": "def f():\n    __all__ = []\n"},
        ["rfob_cli/adaptive/__init__.py: defines no module-level __all__"],
        id="6-all-in-function",
    ),
    pytest.param(
        check_subpackages_define_all,
        {"numerics/__init__.py": None},
        ["rfob_cli/numerics/__init__.py: missing"],
        id="6-no-init",
    ),
    # __main__.py
    pytest.param(
        check_main_imports_only_cli,
        _plus("__main__.py", "from rfob_cli.synthesis import design\n"),
        ["rfob_cli/__main__.py:4:", "only rfob_cli.cli"],
        id="main-imports-design",
    ),
    # __init__.py
    pytest.param(
        check_init_is_lazy,
        _plus("__init__.py", "from rfob_cli.loop import Loop\n"),
        ["rfob_cli/__init__.py:15:", "module-level import of rfob_cli.loop"],
        id="init-eager-import",
    ),
    pytest.param(
        check_init_is_lazy,
        _plus("__init__.py", "try:\n    from . import simulation\nexcept ImportError:\n    pass\n"),
        ["from . import simulation", "module-level import of rfob_cli.simulation"],
        id="init-eager-relative",
    ),
    pytest.param(
        check_init_is_lazy,
        {"__init__.py": CLEAN_TREE["__init__.py"].replace("def __getattr__", "def _getattr")},
        ["defines no module-level __getattr__"],
        id="init-no-getattr",
    ),
]


@pytest.mark.parametrize("checker", CHECKERS, ids=lambda f: f.__name__)
def test_checker_passes_the_clean_fake_tree(tmp_path, checker):
    assert checker(_build(tmp_path, {})) == []


@pytest.mark.parametrize(("checker", "changes", "expected"), VIOLATIONS)
def test_checker_reports_the_violation(tmp_path, checker, changes, expected):
    violations = checker(_build(tmp_path, changes))
    assert len(violations) == 1, violations
    for text in expected:
        assert text in violations[0], violations


def test_every_checker_has_a_self_test():
    tested = {param.values[0] for param in VIOLATIONS}
    assert tested == set(CHECKERS)


@pytest.mark.parametrize(
    ("name", "level", "package", "expected"),
    [
        ("loop", 0, "rfob_cli.cli", "loop"),
        ("", 1, "rfob_cli.loop", "rfob_cli.loop"),
        ("core", 1, "rfob_cli.loop", "rfob_cli.loop.core"),
        ("loop", 2, "rfob_cli.synthesis", "rfob_cli.loop"),
        ("", 2, "rfob_cli.synthesis", "rfob_cli"),
        ("x", 3, "rfob_cli.synthesis", None),
        ("errors", 1, "rfob_cli", "rfob_cli.errors"),
    ],
)
def test_relative_imports_resolve(name, level, package, expected):
    assert _resolve(name, level, package) == expected
