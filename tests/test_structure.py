"""Package structure: module dependencies run one way (no import cycles, even inside functions)."""

from __future__ import annotations

import ast
import os
from pathlib import Path

from conftest import REPO

PKG = REPO / "hyp2former"


def _module_name(path: Path, root: Path = REPO) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str, modules: set[str] | None = None) -> set[str]:
    """Project modules imported anywhere in ``path`` (top level or inside functions).

    With ``modules`` (every module's name), ``from PKG import a, b`` names the submodules
    ``PKG.a`` / ``PKG.b`` where those are modules, and ``PKG`` itself only for names that are not
    (what its ``__init__`` defines or re-exports)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("hyp2former"):
                continue
            subs = {f"{mod}.{a.name}" for a in node.names}
            if modules is None:
                out |= {mod} | subs
            else:
                out |= {m for m in subs if m in modules}
                if any(m not in modules for m in subs):
                    out.add(mod)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("hyp2former"))
    return out


def folder_of(module: str) -> str:
    """A module's folder: its first-level subpackage (``hyp2former.data``), or the module itself
    for the package's top-level files (``hyp2former.config``)."""
    parts = module.split(".")
    return ".".join(parts[:2])


def folder_graph(root: Path = PKG) -> dict[str, dict[str, list[str]]]:
    """``{folder: {folder it imports: [the importing module -> imported module, ...]}}``, every
    import counted (function-level ones included). Importing the package ``hyp2former`` itself
    from inside it is an edge to ``hyp2former`` (its ``__init__`` imports nearly everything)."""
    files = {_module_name(p, root.parent): p for p in root.rglob("*.py")}
    graph: dict[str, dict[str, list[str]]] = {}
    for name, path in files.items():
        src = folder_of(name)
        for dep in _imports(path, name, set(files)):
            dst = folder_of(dep)
            if dep in files and dst != src and not (name == "hyp2former" and dep.startswith("hyp2former.")):
                graph.setdefault(src, {}).setdefault(dst, []).append(f"{name} -> {dep}")
    return graph


PACKAGES = (PKG, REPO / "hyp2former_data", REPO / "hyp2former_eval", REPO / "hyp2former_runtime")


def _graph(roots: tuple[Path, ...] = (PKG,)) -> dict[str, set[str]]:
    files = {_module_name(p): p for root in roots for p in root.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = {d for d in _imports(path, name) if d in files and d != name}
        # A package's __init__ re-exports its children; a child importing its own package's
        # __init__ is not a dependency cycle of modules, so edges into a parent package are dropped.
        graph[name] = {d for d in deps if not name.startswith(d + ".")}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_cycles_between_modules():
    """In all three packages (the model, the evaluation core, the runtime), every import counted,
    those inside functions included."""
    graph = {k: {d for d in v if not d.endswith("__init__")} for k, v in _graph(PACKAGES).items()}
    # Packages (``__init__``) only re-export: drop edges from a package to its own submodules.
    graph = {k: {d for d in v if not d.startswith(k + ".")} for k, v in graph.items()}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])
    # the circle anomaly -> bootstrap -> report -> anomaly (an import inside a method) is gone
    assert "hyp2former_eval.bootstrap" not in graph["hyp2former_eval.anomaly"]


# hyp2former_eval's modules in the order an evaluation flows (hyp2former_eval/__init__.py): the
# shared base, then read files -> per-image sums -> totals / intervals -> gates -> the scoring of
# files -> the results page -> the command. Each imports only modules listed before it.
EVAL_ORDER = ("user_errors", "command", "early_help", "jsonio", "intervals", "table", "drawing",
              "ground_truth", "score_bins", "files", "pq", "anomaly", "open_set", "bootstrap", "gates", "score",
              "page", "cli", "__main__")
# What the deployment runtime may load of it: the base and the files (no scoring, report or page code).
RUNTIME_EVAL = {"user_errors", "command", "drawing", "ground_truth", "score_bins", "files"}


def _eval_place(name: str) -> str:
    """``hyp2former_eval.page.draw`` -> ``page``; ``hyp2former_eval.files`` -> ``files``."""
    return name.split(".")[1] if name.count(".") else "__init__"


def eval_upward_imports(root: Path = REPO / "hyp2former_eval") -> list[str]:
    """Every import in ``hyp2former_eval`` of a module not listed before the importer in
    :data:`EVAL_ORDER` (function-level imports included; the results page's modules import each
    other freely), and every module the order does not place."""
    files = {_module_name(p, root.parent): p for p in root.rglob("*.py")}
    found = [f"{n} is not placed in EVAL_ORDER" for n in files
             if _eval_place(n) not in (*EVAL_ORDER, "__init__")]
    for name, path in files.items():
        src = _eval_place(name)
        if src == "__init__" or src not in EVAL_ORDER:
            continue
        for dep in _imports(path, name, set(files)):
            dst = _eval_place(dep)
            if dep in files and dst != "__init__" and dst != src and (
                    dst not in EVAL_ORDER or EVAL_ORDER.index(dst) > EVAL_ORDER.index(src)):
                found.append(f"{name} -> {dep}")
    return sorted(found)


def test_the_evaluation_flows_one_way_and_the_runtime_loads_no_scoring():
    assert eval_upward_imports() == []
    graph = _graph((REPO / "hyp2former_eval", REPO / "hyp2former_runtime"))
    seen, todo = set(), [n for n in graph if n.startswith("hyp2former_runtime")]
    while todo:  # everything the runtime's modules import, transitively (function level included)
        n = todo.pop()
        if n not in seen:
            seen.add(n)
            todo += graph.get(n, ())
    loaded = {_eval_place(n) for n in seen if n.startswith("hyp2former_eval.")} - {"__init__"}
    assert loaded <= RUNTIME_EVAL, sorted(loaded - RUNTIME_EVAL)
    assert "files" in loaded  # the check sees the runtime's imports at all


def test_the_evaluation_order_check_finds_a_planted_return(tmp_path):
    pkg = tmp_path / "hyp2former_eval"
    (pkg / "page").mkdir(parents=True)
    for f in ("__init__.py", "page/__init__.py"):
        (pkg / f).write_text("")
    (pkg / "files.py").write_text("def read():\n    from .open_set import OpenSetSpec\n")
    (pkg / "open_set.py").write_text("from .files import read\n")
    (pkg / "page" / "draw.py").write_text("from ..files import read\nfrom . import build\n")
    (pkg / "page" / "build.py").write_text("")
    (pkg / "extra.py").write_text("")
    assert eval_upward_imports(pkg) == ["hyp2former_eval.extra is not placed in EVAL_ORDER",
                                        "hyp2former_eval.files -> hyp2former_eval.open_set"]


def _private_imports(roots: tuple[Path, ...]) -> list[str]:
    """``file: from X import _name`` for every import of another module's private name."""
    found = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom):
                    found += [f"{path.name}: from {'.' * node.level}{node.module or ''} import {a.name}"
                              for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_no_module_imports_another_modules_private_name(tmp_path):
    assert _private_imports((*PACKAGES, REPO / "benchmarks", REPO / "tools", REPO / "datasets")) == []
    (tmp_path / "m.py").write_text("from .pq import _hidden, visible\n")  # negative control
    assert _private_imports((tmp_path,)) == ["m.py: from .pq import _hidden"]


def test_nothing_outside_tests_puts_tests_on_sys_path():
    """Benchmarks and tools import nothing from ``tests/`` (shared helpers live in the package or
    in ``benchmarks/``)."""
    offenders = [f"{p.relative_to(REPO)}: {line.strip()}"
                 for d in (*PACKAGES, REPO / "benchmarks", REPO / "tools", REPO / "datasets") for p in d.rglob("*.py")
                 for line in p.read_text().splitlines()
                 if ("sys.path" in line and "tests" in line) or line.lstrip().startswith(("from conftest",
                                                                                           "from test_"))]
    assert offenders == []


def test_the_two_reported_circles_are_gone():
    g = _graph()
    assert "hyp2former.model_zoo" not in g["hyp2former.config"]
    assert not any(d.startswith("hyp2former.model_zoo") for d in g["hyp2former.config"])
    assert not any(d.startswith("hyp2former.solver") for d in g["hyp2former.hyperbolic.proxies"])


def test_folders_depend_one_way_function_level_imports_included():
    graph = folder_graph()
    simple = {k: set(v) for k, v in graph.items()}
    cycle = _cycle(simple)
    assert cycle is None, " -> ".join(cycle) + ": " + "; ".join(
        e for a, b in zip(cycle, cycle[1:]) for e in graph[a][b])


def test_the_folder_check_finds_a_planted_loop(tmp_path):
    """Negative control: two folders that import each other inside functions form a loop."""
    pkg = tmp_path / "hyp2former"
    for sub in ("alpha", "beta"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "alpha" / "a.py").write_text("def f():\n    from ..beta import b\n")
    (pkg / "beta" / "b.py").write_text("def g():\n    from hyp2former.alpha.a import f\n")
    graph = {k: set(v) for k, v in folder_graph(pkg).items()}
    assert _cycle(graph) is not None


# --------------------------------------------------------------------------- the data package by kind

DATA_KINDS = ("core", "datasets", "dataset_mappers")
# What each kind of hyp2former.data may import of the others: the core nothing (no family).
# The data tools need no torch: they are hyp2former_data's.
DATA_ALLOWED = {"core": set(), "dataset_mappers": {"core"}, "datasets": {"core"}}


def data_edges(root: Path = PKG) -> dict[str, dict[str, list[str]]]:
    """``{kind: {kind it imports: [module -> module, ...]}}`` between the subpackages of
    ``hyp2former.data`` (function-level imports included)."""
    files = {_module_name(p, root.parent): p for p in root.rglob("*.py")}
    out: dict[str, dict[str, list[str]]] = {}
    for name, path in files.items():
        parts = name.split(".")
        if parts[:2] != ["hyp2former", "data"] or len(parts) < 3 or parts[2] not in DATA_KINDS:
            continue
        for dep in _imports(path, name, set(files)):
            dp = dep.split(".")
            if dp[:2] == ["hyp2former", "data"] and len(dp) > 2 and dp[2] in DATA_KINDS and dp[2] != parts[2]:
                out.setdefault(parts[2], {}).setdefault(dp[2], []).append(f"{name} -> {dep}")
    return out


def upward_imports(root: Path = PKG) -> list[str]:
    """Every import of a package that contains the importing module (``import hyp2former`` in a
    module of it, ``from .. import NAME`` of a name its parent package's ``__init__`` defines):
    such an import runs the whole package above the module."""
    files = {_module_name(p, root.parent): p for p in root.rglob("*.py")}
    found = []
    for name, path in files.items():
        for dep in _imports(path, name, set(files)):
            if dep in files and name.startswith(dep + ".") and files[dep].name == "__init__.py":
                found.append(f"{name} -> {dep}")
    return sorted(found)


def test_the_data_kinds_exist_and_the_core_imports_no_family():
    for kind in DATA_KINDS:
        assert (PKG / "data" / kind / "__init__.py").is_file(), kind
    assert not [p.name for p in (PKG / "data").glob("*.py") if p.name != "__init__.py"], "data/ keeps only its kinds"
    edges = data_edges()
    bad = [e for kind, deps in edges.items() for dst, es in deps.items() if dst not in DATA_ALLOWED[kind] for e in es]
    assert not bad, bad


def test_no_module_imports_a_package_above_it():
    assert upward_imports() == []


def test_the_structure_checks_find_planted_defects(tmp_path):
    """Negative controls: a core module importing a family, and a mapper importing the package."""
    pkg = tmp_path / "hyp2former"
    for sub in ("", "data", *(f"data/{k}" for k in DATA_KINDS)):
        (pkg / sub).mkdir(parents=True, exist_ok=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "data" / "datasets" / "family.py").write_text("X = 1\n")
    (pkg / "data" / "core" / "reader.py").write_text("def f():\n    from ..datasets import family\n")
    (pkg / "data" / "dataset_mappers" / "mapper.py").write_text("import hyp2former\n")
    edges = data_edges(pkg)
    assert edges == {"core": {"datasets": ["hyp2former.data.core.reader -> hyp2former.data.datasets.family"]}}
    assert upward_imports(pkg) == ["hyp2former.data.dataset_mappers.mapper -> hyp2former"]


def _absolute_imports(tree: ast.Module, tops: tuple[str, ...]) -> list[str]:
    """The modules under the top-level packages ``tops`` that ``tree`` imports anywhere (function
    level included; relative imports are the package's own)."""
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and not n.level}
    return sorted(n for n in names if n.split(".")[0] in tops)


def test_the_evaluation_core_imports_neither_torch_nor_detectron2_nor_the_training_code():
    """``hyp2former_eval`` (the file evaluator and its command) runs with NumPy and OpenCV alone."""
    eval_pkg = REPO / "hyp2former_eval"
    # The results page draws with detectron2's Visualizer where it is installed: those imports,
    # and only those, sit inside the one class that uses them (never at module level).
    optional = {"page/draw.py": {"torch", "detectron2.data.catalog", "detectron2.utils.visualizer"}}
    for path in eval_pkg.rglob("*.py"):
        tree = ast.parse(path.read_text())
        heavy = _absolute_imports(tree, ("torch", "detectron2", "hyp2former", "fvcore"))
        allowed = optional.get(path.relative_to(eval_pkg).as_posix(), set())
        assert not [n for n in heavy if n not in allowed], (path.name, heavy)
        top = {a.name for n in tree.body if isinstance(n, ast.Import) for a in n.names}
        top |= {n.module or "" for n in tree.body if isinstance(n, ast.ImportFrom)}
        assert not top & allowed, (path.name, top & allowed)
    import subprocess
    import sys

    code = ("import sys; import hyp2former_eval.cli, hyp2former_eval.__main__, hyp2former_eval.page.cli; "
            "print(sorted(m for m in ('torch', 'detectron2', 'hyp2former') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr


# Imports of hyp2former_data beyond the rule, each in the one module that needs it: the
# Lost&Found converter labels obstacles with OpenCV's connected components, and the data check
# imports `hyp2former` for a name that only its import registers (the generated shapes_ow splits).
DATA_PACKAGE_ALLOWED = {"prepare_lostandfound.py": ["cv2"], "check.py": ["hyp2former"]}


def test_the_data_tools_package_and_its_commands_load_no_torch(tmp_path):
    """``hyp2former_data`` imports neither torch, detectron2 nor ``hyp2former`` (statically, function
    level included; :data:`DATA_PACKAGE_ALLOWED` apart), ``tools/make_openworld_split.py`` writes a
    split and ``tools/make_hierarchy.py`` drafts and checks its hierarchy without loading them or
    OpenCV, and ``tools/check_data.py`` checks the split's datasets from their description file and
    reports a built-in family's missing files without loading torch, detectron2 or ``hyp2former``."""
    import json
    import subprocess
    import sys

    import numpy as np
    from PIL import Image

    for path in (REPO / "hyp2former_data").rglob("*.py"):
        heavy = _absolute_imports(ast.parse(path.read_text()), ("torch", "detectron2", "hyp2former", "fvcore", "cv2"))
        assert heavy == DATA_PACKAGE_ALLOWED.get(path.name, []), (path.name, heavy)
    cats = [{"id": 1, "name": "apple", "isthing": 1}, {"id": 2, "name": "plum", "isthing": 1},
            {"id": 3, "name": "table", "isthing": 0}]

    def split(image_ids: range) -> dict:
        images = [{"id": i, "file_name": f"{i}.jpg", "width": 8, "height": 8} for i in image_ids]
        anns = [{"image_id": i, "file_name": f"{i}.png",
                 "segments_info": [{"id": 1, "category_id": 1 + i % 2, "area": 4, "iscrowd": 0},
                                   {"id": 2, "category_id": 3, "area": 60, "iscrowd": 0}]} for i in image_ids]
        return {"images": images, "annotations": anns, "categories": cats}

    (tmp_path / "train.json").write_text(json.dumps(split(range(6))))
    (tmp_path / "val.json").write_text(json.dumps(split(range(6, 12))))
    (tmp_path / "images").mkdir()
    (tmp_path / "panoptic").mkdir()
    ids = np.full((8, 8), 2, np.uint8)
    ids[:2, :2] = 1  # segment 1: 4 pixels, segment 2: 60 (id = R + 256 G + 256^2 B)
    for i in range(12):
        Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "images" / f"{i}.jpg")
        Image.fromarray(np.stack([ids, 0 * ids, 0 * ids], -1)).save(tmp_path / "panoptic" / f"{i}.png")
    (tmp_path / "fruit.yaml").write_text(
        "categories: out/fruit_split.json\nhierarchy: h3.yaml\nunknown_classes: [plum]\ndatasets:\n"
        "  fruit_train: {images: images, panoptic: panoptic, json: out/fruit_train.json, role: train}\n"
        "  fruit_val_open: {images: images, panoptic: panoptic, json: out/fruit_val_open.json, role: report}\n")

    def run(runs: list[tuple[str, list[str]]], modules: tuple[str, ...]) -> subprocess.CompletedProcess:
        code = ("import runpy, sys\nstatus = []\n"
                f"for tool, args in {[(str(REPO / 'tools' / t), a) for t, a in runs]!r}:\n"
                "    sys.argv = [tool, *args]\n"
                "    try:\n        runpy.run_path(tool, run_name='__main__')\n    except SystemExit as e:\n"
                "        status.append(e.code)\n"
                f"print(status, sorted(m for m in {modules!r} if m in sys.modules))")
        return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                              env={**os.environ, "DETECTRON2_DATASETS": str(tmp_path / "none")})

    r = run([("make_openworld_split.py", ["--train-json", "train.json", "--val-json", "val.json", "--unknown", "plum",
                                          "--output", "out", "--prefix", "fruit"]),
             ("make_hierarchy.py", ["--categories", "out/fruit_split.json", "--unknown", "plum", "--levels", "3",
                                    "--output", "h3.yaml"]),
             ("make_hierarchy.py", ["--check", "h3.yaml", "--categories", "out/fruit_split.json",
                                    "--unknown", "plum"])],
            ("torch", "detectron2", "hyp2former", "cv2"))
    assert r.stdout.strip().splitlines()[-1] == "[0, 0, 0] []", r.stdout + r.stderr
    train = json.loads((tmp_path / "out" / "fruit_train.json").read_text())
    assert {c["name"] for c in train["categories"]} == {"apple", "table"}
    assert "checked h3.yaml" in r.stdout and "{held_out: plum}" in (tmp_path / "h3.yaml").read_text()
    r = run([("check_data.py", ["--register", "fruit.yaml"]), ("check_data.py", ["coco"])],
            ("torch", "detectron2", "hyp2former"))
    assert r.stdout.strip().splitlines()[-1] == "[0, 2] []", r.stdout + r.stderr
    assert "ok: fruit_val_open: 3 images, every record read" in r.stdout, r.stdout
    assert "error: dataset 'coco_2017_train_panoptic_ow': image folder not found" in r.stderr, r.stderr
