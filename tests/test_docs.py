"""The documentation matches the code: every config key and every CLI command is documented."""

import ast
import builtins
import importlib
import pkgutil
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

from pydantic import BaseModel

import ubfmpc
from ubfmpc.cli import app
from ubfmpc.config import PLANT_PARAMS, Config


def _leaf_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    keys = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            keys += _leaf_keys(ann, f"{prefix}{name}.")
        else:
            keys.append(prefix + name)
    return keys


def test_every_config_key_is_documented() -> None:
    text = Path("docs/configuration.md").read_text()
    documented = set(re.findall(r"^\| `([\w.]+)` \|", text, flags=re.M))
    plant_params = {f"plant.params.{k}" for m in PLANT_PARAMS.values() for k in m.model_fields}
    assert documented == set(_leaf_keys(Config)) | plant_params


def test_every_command_is_in_the_readme() -> None:
    readme = Path("README.md").read_text()
    assert readme.lstrip().startswith("# ubfmpc")
    head = readme[:400]
    assert "make run" in head and "make test" in head
    for command in app.registered_commands:
        name = command.name or command.callback.__name__  # type: ignore[union-attr]
        assert f"ubfmpc {name}" in readme, name


# --- every file, module and name the docs cite exists --------------------------------------

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "ubfmpc"
_SUFFIXES = ("py", "md", "yaml", "yml", "toml", "ipynb", "png", "svg", "pdf", "json")
# a path: ends in a known suffix, or starts at one of the repository's top folders
_PATH = re.compile(
    r"(?<![\w/.~<>{*-])((?:\.\./)?(?:[\w.-]+/)*[\w-]+\.(?:" + "|".join(_SUFFIXES) + r"))(?![\w/-])"
    r"|(?<![\w/.~-])((?:src|docs|tests|configs|examples|benchmarks)/[\w./-]*[\w/])(?![\w-])"
)
_LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")
_URL = re.compile(r"\w+://\S+")
_DOTTED = r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+"
_ROLE = re.compile(r":(?:mod|func|class|meth|data|attr|obj|exc):`~?\.?([\w.]+)`")
_CODE = re.compile(r"``([^`\n]+)``|`([^`\n]+)`")
_ABSOLUTE = re.compile(r"(?<![\w.])(ubfmpc(?:\.[A-Za-z_]\w*)+)")


def _config_keys() -> set[str]:
    """Every config key and section, which read like ``module.name`` (``reference.points``)."""
    keys = set(_leaf_keys(Config)) | {f"plant.params.{k}" for m in PLANT_PARAMS.values()
                                       for k in m.model_fields}  # fmt: skip
    return keys | {k.rsplit(".", i)[0] for k in keys for i in range(1, k.count(".") + 1)}


def _written_names() -> set[str]:
    """The file names the code writes (string literals in src/): outputs, not repository files."""
    names = set()
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                names.add(node.value)
    return names


def _resolve(dotted: str, *namespaces: str) -> bool:
    """``dotted`` names an importable module or an attribute reachable from one, looked up as
    written and then from each of ``namespaces`` (dotted paths: a module, its class, its
    package) and the builtins; modules by importlib, the rest by getattr, dataclass and pydantic
    fields included."""
    return any(_reachable(f"{ns}.{dotted}" if ns else dotted) for ns in ("", *namespaces)) or (
        hasattr(builtins, dotted)
    )


def _reachable(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        return _has_path(obj, parts[i:])
    return False


def _has_path(obj: object, rest: list[str]) -> bool:
    for k, part in enumerate(rest):
        fields = {**getattr(obj, "__dataclass_fields__", {}), **getattr(obj, "model_fields", {})}
        fields |= getattr(obj, "__annotations__", {}) if isinstance(obj, type) else {}
        if part in fields and not hasattr(obj, part):
            return k == len(rest) - 1  # a field without a default: nothing further to look up
        if not hasattr(obj, part):
            return False
        obj = getattr(obj, part)
    return True


@dataclass(frozen=True)
class _Text:
    """A text that cites: where it is, the folder its relative paths start from, and the
    namespaces its unqualified names are looked up in (its module, class and package)."""

    where: str
    text: str
    folder: Path
    namespaces: tuple[str, ...] = ()


def _docstrings(path: Path) -> list[_Text]:
    """The docstrings of a module of src/ (and, in report/claims.py, every string: the claims'
    statements, rules and notes that the report prints)."""
    tree = ast.parse(path.read_text())
    module = ".".join(path.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__")
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    where = str(path.relative_to(ROOT))
    found = [_Text(f"{where}:1", ast.get_docstring(tree, clean=False) or "", path.parent,
                   (module, package, "ubfmpc"))]  # fmt: skip
    scopes: list[tuple[ast.AST, str]] = [(tree, module)]
    while scopes:
        node, scope = scopes.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                inner = f"{scope}.{child.name}" if isinstance(child, ast.ClassDef) else scope
                doc = ast.get_docstring(child, clean=False) or ""
                names = (inner, scope, module, package, "ubfmpc")
                found.append(_Text(f"{where}:{child.lineno}", doc, path.parent, names))
                scopes.append((child, inner))
    if path.name == "claims.py":
        found += [
            _Text(f"{where}:{n.lineno}", n.value, path.parent, (module, package, "ubfmpc"))
            for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
        ]
    return found


def _citing_texts() -> list[_Text]:
    """The README, docs/*.md and the docstrings of src/."""
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    texts = [_Text(str(p.relative_to(ROOT)), p.read_text(), p.parent) for p in docs]
    return texts + [t for p in sorted(SRC.rglob("*.py")) for t in _docstrings(p)]


def _dead_paths(text: _Text, ours: set[str], written: set[str], files: set[str]) -> list[str]:
    """Links and paths that name no file. A path with a folder must exist from the citing
    file's folder, the repository, docs/ or src/ubfmpc/; a bare file name must exist somewhere
    in the repository when it reads as ours (a module's or a document's name) — others, such
    as a user's ``plant.py``, are examples. Files the code writes are outputs, not cited files."""
    plain = _URL.sub(" ", text.text)
    cited = {m.group(1) or m.group(2) for m in _PATH.finditer(plain)}
    links = {m.group(1) for m in _LINK.finditer(plain)}
    dead = [p for p in links if not (text.folder / p).exists()]
    for p in cited - links:
        path = Path(p)
        output = path.name in written or (path.suffix != ".py" and path.stem in written)
        if p.startswith("results/") or output:
            continue
        if "/" not in p:
            if path.name not in files and (path.stem in ours or path.suffix == ".md"):
                dead.append(p)
        elif not any((base / p).exists() for base in (text.folder, ROOT, ROOT / "docs", SRC)):
            dead.append(p)
    return dead


def _dead_names(text: _Text, top: set[str], config_keys: set[str]) -> list[str]:
    """Sphinx roles, ``ubfmpc.…`` names and backticked ``module.name`` (``module`` one of
    ubfmpc's, not a config key) that resolve to nothing."""
    plain = _URL.sub(" ", text.text)
    dead = [r for r in _ROLE.findall(plain) if not _resolve(r, *text.namespaces)]
    dead += [n for n in _ABSOLUTE.findall(plain) if not _resolve(n)]
    for m in _CODE.finditer(_ROLE.sub(" ", plain.replace("```", "\n"))):
        code = re.sub(r"\(.*\)$", "", m.group(1) or m.group(2))
        if not re.fullmatch(_DOTTED, code) or code.split(".")[0] not in top:
            continue
        if code in config_keys or code.rsplit(".", 1)[1] in _SUFFIXES:
            continue  # a config key (``reference.points``) or a file name (a path)
        if not _resolve(f"ubfmpc.{code}"):
            dead.append(code)
    return dead


def _module_names() -> tuple[set[str], set[str]]:
    """ubfmpc's top-level modules and packages, and the last part of every module's name."""
    modules = [m.name for m in pkgutil.walk_packages(ubfmpc.__path__, "ubfmpc.")]
    return {m.split(".")[1] for m in modules}, {m.rsplit(".", 1)[1] for m in modules}


def _dead_in(text: _Text, written: set[str], files: set[str]) -> list[str]:
    top, ours = _module_names()
    found = _dead_paths(text, ours, written, files) + _dead_names(text, top, _config_keys())
    return sorted(set(found))


def dead_references() -> list[str]:
    """Every cited path, module and name that does not exist, as ``where: reference``."""
    skip = {".git", ".venv", "node_modules"}
    files = {p.name for p in ROOT.rglob("*") if not skip & set(p.relative_to(ROOT).parts)}
    written = _written_names()
    return [f"{t.where}: {ref}" for t in _citing_texts() for ref in _dead_in(t, written, files)]


def test_every_cited_file_module_and_name_exists() -> None:
    dead = dead_references()
    assert not dead, "dead references:\n" + "\n".join(dead)


_OUTSIDE = re.compile(r"/work/|\b(?:DESIGN|STYLE)\.md\b|\bhabit \d+", re.I)


def test_nothing_cites_outside_the_repository() -> None:
    """No tracked text cites a document that is not in the repository (a shared folder of the
    machine it was written on, its design or style notes by number)."""
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    cites = [
        f"{name}:{i}: {line.strip()}"
        for name in tracked
        if name != "tests/test_docs.py"
        and (ROOT / name).suffix in {".py", ".md", ".yaml", ".toml", ".ipynb", ""}
        for i, line in enumerate((ROOT / name).read_text(errors="replace").splitlines(), 1)
        if _OUTSIDE.search(line)
    ]
    assert not cites, "\n".join(cites)


def test_the_reference_check_flags_dead_references_and_not_prose() -> None:
    dead = [
        "`mpc.py`", "`config.py`", "`src/ubfmpc/archive.py`", "`experiment.VELOCITY_BOUND`",
        ":class:`~ubfmpc.loop.NoSuchThing`", "`ubfmpc.nosuch`", "[the model](nosuch.md)",
        "`configs/nosuch.yaml`", "docs/img/nosuch.png",
    ]  # fmt: skip
    alive = [
        "`mpc/qr.py`", "[the robot](robot.md)", "`plants.pkm4rrr.STATE_BOUND`", "m/s and I/O",
        "`controller.horizon`", "`reference.points`", "a user's `plant.py`", "`np.int64`",
        "`results/exp1.h5`", "`Run.to_xarray`", "`ubfmpc.run(cfg)`", ":mod:`ubfmpc.api`",
        "`configs/exp1.yaml`", "examples/pendulum.py", "`loop.RunResult.steps`", "`json.py`",
    ]  # fmt: skip
    for text in dead:
        assert _dead_in(_Text("t", text, ROOT / "docs"), set(), {"pendulum.py"}), text
    for text in alive:
        assert not _dead_in(_Text("t", text, ROOT / "docs"), set(), {"pendulum.py"}), text


def test_the_4rrr_is_ours_not_the_papers() -> None:
    """The paper names a planar parallel robot with four inputs and three outputs, no mechanism:
    nothing calls the 4-RRR the paper's, and reproduction.md lists it among ours."""
    texts = [
        "README.md",
        *(str(p) for p in Path("docs").glob("*.md")),
        *(str(p) for p in Path("configs").rglob("*.yaml")),
        *(str(p) for p in Path("src").rglob("*.py")),
    ]
    for name in texts:
        assert not re.search(r"paper's[^.\n]{0,30}4-RRR", Path(name).read_text()), name
    repro = Path("docs/reproduction.md").read_text()
    papers, ours = repro.split("**Ours**", 1)
    assert "4-RRR" not in papers and "4-RRR" in ours.split("##", 1)[0]


def test_claim_e_is_read_as_the_data_show() -> None:
    """Claim (e): InCF/StCF du_rms is 0.93 with UBF, 1.01 with WIN; the docs do not read it as
    "the penalty makes the control smoother"."""
    repro = Path("docs/reproduction.md").read_text()
    assert "makes the control smoother" not in repro
    assert "1.01 with WIN" in repro


def test_the_enclosure_and_box_numbers_of_estimators_md_are_those_of_a_run() -> None:
    """docs/estimators.md quotes the seed-0 Exp. I run (UBF & InCF): where its box misses the
    true state, and how wide the position boxes are. Recomputed here from that run."""
    import numpy as np

    import ubfmpc

    r = ubfmpc.run(ubfmpc.config_of("configs/exp1.yaml")).result
    outside = ~((r.x_lo <= r.x) & (r.x <= r.x_hi))
    names = r.plant.state_names
    counts = dict(zip(names, outside.sum(axis=0).tolist(), strict=True))
    text = Path("docs/estimators.md").read_text()
    assert f"ψ̇ is outside at {counts['ψ̇']} of the {r.x.shape[0]} samples" in text, counts
    assert f"ψ is outside at {counts['ψ']} samples" in text, counts
    assert all(counts[s] == 0 for s in names if s not in ("ψ", "ψ̇"))
    half = (r.x_hi[1:, :2] - r.x_lo[1:, :2]) / 2
    p5, p95 = np.percentile(half, 5, axis=0).min(), np.percentile(half, 95, axis=0).max()
    quoted = f"{p5 * 1e4:.1f}–{p95 * 1e4:.1f}·10⁻⁴ m for 90 % of the samples"
    assert quoted in text, quoted
