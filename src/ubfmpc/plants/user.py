"""A user's plant named by ``module:attr``: which modules may provide one, how the module is found
without running anything else, and what identifies its code in the run identity.

A config that names a module runs that module's code, as running a script would. So the module
must be the user's own — a file under a *user root*: the config file's directory, the working
directory or a directory given to :func:`add_search_path` — or an installed package's plant
declared in the entry-point group :data:`ENTRY_POINT_GROUP`. Attributes of the standard library
and of other installed packages (``subprocess:getoutput``, ``os:system``, ``numpy:zeros``) are
refused before anything is imported or called, and so is a name of the user's module that it
only imported from elsewhere: the plant is a class or function the user's module defines.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import importlib.machinery
import importlib.metadata
import importlib.util
import inspect
import os
import site
import sys
import sysconfig
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .base import describe

#: The entry-point group by which an installed package declares its plants
#: (``[project.entry-points."ubfmpc.plants"] pendulum = "mypkg.plants:Pendulum"``).
ENTRY_POINT_GROUP = "ubfmpc.plants"

#: Directories added by :func:`add_search_path` (with the working directory, the user roots).
_ROOTS: list[Path] = []

#: The methods a plant class must define (the rest of the contract is checked on the object).
_REQUIRED_METHODS = ("linear_like", "derivative")


def add_search_path(paths: Sequence[str | os.PathLike[str]]) -> None:
    """Put ``paths`` (and the working directory) on ``sys.path`` for ``module:attr`` plants and
    count them as user roots."""
    for p in [*paths, os.getcwd()]:
        root = Path(p).resolve()
        if str(root) not in sys.path:
            sys.path.append(str(root))
        if root not in _ROOTS:
            _ROOTS.append(root)


def _roots() -> list[Path]:
    cwd = Path.cwd().resolve()
    return _ROOTS if cwd in _ROOTS else [*_ROOTS, cwd]


@functools.cache
def _installed_dirs() -> tuple[Path, ...]:
    """Where the standard library and installed packages live (never a user's module, even
    under a user root, as a ``.venv`` inside a project is), and ubfmpc's own package."""
    dirs = {p for key, p in sysconfig.get_paths().items() if key.endswith(("lib", "stdlib"))}
    dirs |= {*site.getsitepackages(), site.getusersitepackages()}
    dirs.add(str(Path(__file__).resolve().parents[1]))
    return tuple(Path(d).resolve() for d in dirs if d and Path(d).resolve() != Path("/"))


def is_local(file: str | os.PathLike[str]) -> bool:
    """True for a file of the user's own: under a user root, not installed code."""
    path = Path(file).resolve()
    if any(path.is_relative_to(d) for d in _installed_dirs()):
        return False
    return any(path.is_relative_to(r) for r in _roots())


def _spec(name: str) -> importlib.machinery.ModuleSpec | None:
    """The spec an import of ``name`` would use, found without running any module (a parent
    package is looked into, not imported); ``None`` if there is no such module."""
    loaded = sys.modules.get(name)
    if loaded is not None:
        return getattr(loaded, "__spec__", None)
    parent, _, _ = name.rpartition(".")
    try:
        if not parent:
            return importlib.util.find_spec(name)
        outer = _spec(parent)
        where = outer.submodule_search_locations if outer is not None else None
        return importlib.machinery.PathFinder.find_spec(name, list(where)) if where else None
    except (ImportError, ValueError):
        return None


def _origin(name: str) -> str | None:
    spec = _spec(name)
    return spec.origin if spec is not None and spec.has_location else None


def _shadowed(top: str, dirs: Sequence[Path], origin: str | None) -> Path | None:
    """A file of the user's named like module ``top`` in ``dirs`` that an import of ``top``
    does not load (``origin`` is what it loads instead)."""
    for d in dirs:
        for candidate in (d / f"{top}.py", d / top / "__init__.py"):
            if candidate.is_file() and (origin is None or Path(origin).resolve() != candidate):
                return candidate
    return None


def _shadow_problem(top: str, file: Path, origin: str | None) -> str:
    what = "the standard library's" if top in sys.stdlib_module_names else "an installed"
    where = f" ({origin})" if origin else ""
    return (
        f"your {file} is shadowed by {what} module {top!r}{where}, which an import of {top!r} "
        f"loads instead; rename your file (e.g. {top}_plant.py) and the import or plant.model "
        "with it"
    )


@functools.cache
def _declared() -> dict[str, importlib.metadata.EntryPoint]:
    """The installed plants: ``module:attr`` → its entry point of :data:`ENTRY_POINT_GROUP`."""
    eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    return {ep.value.replace(" ", ""): ep for ep in eps}


def _entry_point(model: str) -> importlib.metadata.EntryPoint | None:
    """The entry point of :data:`ENTRY_POINT_GROUP` whose value is ``model``, if any."""
    return _declared().get(model)


def _require_users_module(model: str, module_name: str) -> None:
    """``ValueError`` unless ``module_name`` is a module of the user's (see the module doc)."""
    origin = _origin(module_name)
    if origin is not None and is_local(origin):
        return
    top = module_name.partition(".")[0]
    shadow = _shadowed(top, _roots(), origin)
    if shadow is not None:
        raise ValueError(_shadow_problem(top, shadow, origin))
    if _spec(module_name) is None:
        raise ValueError(
            f"cannot import module {module_name!r} (no such module); put it beside the config "
            "file or in the working directory"
        )
    what = "the standard library" if top in sys.stdlib_module_names else "an installed package"
    raise ValueError(
        f"{model!r} is not a plant of yours: {module_name!r} belongs to {what}; a plant is a "
        "class or function defined in your own module (a file beside the config or in the "
        f"working directory) or an installed plant declared in the entry-point group "
        f"{ENTRY_POINT_GROUP!r}"
    )


def _defining_file(target: Any) -> str | None:
    func = target.__func__ if inspect.ismethod(target) else target
    if not (inspect.isclass(func) or inspect.isfunction(func)):
        return None
    try:
        return inspect.getfile(func)
    except (TypeError, OSError):
        return None


def _require_defined_by_user(model: str, target: Any) -> None:
    """``ValueError`` unless ``target`` is a class or function defined in a file of the user's
    (not, say, a function the user's module imported from the standard library)."""
    file = _defining_file(target)
    if file is None:
        raise ValueError(
            f"{model!r} is a {type(target).__name__}, not a class or function; name the plant's "
            "class or factory"
        )
    if not is_local(file):
        raise ValueError(
            f"{model!r} is defined in {file}, not in your module; a plant is a class or function "
            "your own module defines"
        )


def _check_class(model: str, target: Any) -> None:
    """A class must define the plant's required methods: checked before it is called."""
    if not inspect.isclass(target):
        return
    missing = [m for m in _REQUIRED_METHODS if not callable(getattr(target, m, None))]
    if missing:
        methods = " and ".join(f"`{m}`" for m in missing)
        raise ValueError(f"plant {model!r} lacks the method {methods} (see docs/plants.md)")


def resolve_user(model: str) -> Callable[..., Any]:
    """The class or factory of a ``module:attr`` plant, once it is known to be the user's own
    or a declared plant, and a class keeps the contract's methods. ``ValueError`` otherwise."""
    module_name, _, attr = model.partition(":")
    if not module_name or not attr:
        raise ValueError(f"{model!r}: expected `module:attr`, e.g. `mypackage.plants:Pendulum`")
    declared = _entry_point(model) is not None
    if not declared:
        _require_users_module(model, module_name)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(
            f"cannot import module {module_name!r} ({exc}); put it beside the config file, in "
            "the working directory or install it"
        ) from None
    except (Exception, SystemExit) as exc:  # the user's module failed while importing
        raise ValueError(f"importing {module_name!r} failed: {describe(exc)}") from None
    target: Any = module
    for part in attr.split("."):
        target = getattr(target, part, None)
        if target is None:
            raise ValueError(f"module {module_name!r} has no attribute {attr!r}")
    if not declared:
        _require_defined_by_user(model, target)
    if not callable(target):
        raise ValueError(f"{model!r} is not a class or factory (not callable)")
    _check_class(model, target)
    return target


# ----------------------------------------------------------------------------- fingerprint
@functools.lru_cache(maxsize=256)
def _imported_names(source: bytes, package: str) -> tuple[str, ...]:
    """The modules a source imports (``import a.b`` → a, a.b; ``from a import b`` → a, a.b;
    relative imports resolved in ``package``), wherever in the file the import stands."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return ()
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bases = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            try:
                base = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
            except (ImportError, ValueError):
                continue
            bases = [base, *(f"{base}.{a.name}" for a in node.names if a.name != "*")]
        else:
            continue
        for name in bases:
            parts = name.strip(".").split(".")
            names += [".".join(parts[: i + 1]) for i in range(len(parts))]
    return tuple(dict.fromkeys(names))


def local_sources(module_name: str, file: str) -> dict[str, bytes]:
    """The source of module ``module_name`` (its ``file``) and of every module of the user's it
    imports, transitively: module name → bytes. ``ValueError`` for a sibling file of the user's
    that an import of its name does not load (a ``json.py`` beside the plant, where ``import
    json`` loads the standard library's)."""
    found: dict[str, bytes] = {}
    todo = [(module_name, file)]
    while todo:
        name, path = todo.pop()
        if name in found:
            continue
        found[name] = source = Path(path).read_bytes()
        is_package = Path(path).name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        for imported in _imported_names(source, package):
            origin = _origin(imported)
            if origin is not None and is_local(origin):
                todo.append((imported, origin))
            elif "." not in imported:
                shadow = _shadowed(imported, [Path(path).resolve().parent], origin)
                if shadow is not None:
                    raise ValueError(_shadow_problem(imported, shadow, origin))
    return found


def fingerprint_user(model: str) -> str:
    """``module@sha256[:16]`` of the sources of a user plant's module and the modules of the
    user's it imports (names and contents, sorted by name), or ``module==version`` of an
    installed plant's distribution."""
    module_name = model.partition(":")[0]
    module = sys.modules.get(module_name) or importlib.import_module(module_name)
    source = getattr(module, "__file__", None)
    if source and Path(source).is_file() and is_local(source):
        digest = hashlib.sha256()
        for name, text in sorted(local_sources(module_name, source).items()):
            digest.update(f"{name}\0{hashlib.sha256(text).hexdigest()}\n".encode())
        return f"{module_name}@{digest.hexdigest()[:16]}"
    ep = _entry_point(model)
    if ep is not None and ep.dist is not None:
        return f"{module_name}=={ep.dist.version}"
    try:
        return f"{module_name}=={importlib.metadata.version(module_name.split('.')[0])}"
    except importlib.metadata.PackageNotFoundError:
        return f"{module_name}@unknown"
