"""Every command-line tool has one shape (docs/GETTING_STARTED.md, "The command-line tools"):
a library module with ``parser()`` and ``main(argv)``, a shim where the docs call it by a path,
one ``--help`` layout, one error convention (one ``error:`` line, exit status 2, ``--debug`` for
the traceback)."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys

import pytest

from conftest import REPO
from hyp2former_eval.command import command_parser, run_command
from hyp2former_eval.user_errors import CommandError, UserInputError

DOC = REPO / "docs" / "GETTING_STARTED.md"
NOT_COMMANDS = {"setup_env.py", "thread_policy.py"}  # plain Python before any environment; an import


def table() -> list[tuple[str, str]]:
    """``(command, module)`` of every row of the documented table."""
    text = DOC.read_text().split("## The command-line tools", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `python ([^`]+)`[^|]*\| [^|]+ \| `([a-z0-9_.]+)` \|$", text, flags=re.M)
    assert len(rows) >= 19, rows
    return rows


def test_the_table_lists_every_shim_and_each_shim_calls_its_module():
    rows = table()
    listed = {cmd.split()[0] for cmd, _ in rows if not cmd.startswith("-m")}
    shims = {f"{d}/{p.name}" for d in ("tools", "datasets") for p in (REPO / d).glob("*.py")
             if p.name not in NOT_COMMANDS}
    assert shims == listed, (sorted(shims - listed), sorted(listed - shims))
    for cmd, module in rows:
        if cmd.startswith("-m"):
            pkg = cmd.split()[1]
            path = REPO / pkg.replace(".", "/")
            shim = (path / "__main__.py") if path.is_dir() else path.with_suffix(".py")
        else:
            shim = REPO / cmd.split()[0]
        text = shim.read_text()
        leaf = module.rsplit(".", 1)[1]
        assert f"from {module} import main" in text or f"from .{leaf} import main" in text, (shim, module)
        code = [ln for ln in text.split('"""')[-1].splitlines() if ln.strip() and not ln.startswith(("#", " "))]
        assert all(ln.startswith(("from ", "import ", "if __name__", "__all__", "thread_policy()")) for ln in code), \
            (shim, code)


@pytest.mark.parametrize("row", table(), ids=lambda r: r[0].split()[-1])
def test_each_module_has_the_one_shape(row):
    cmd, module = row
    mod = importlib.import_module(module)
    assert module.endswith("_cli") or module.endswith(".cli") or module == "hyp2former.experiments.paper_plan"
    assert callable(mod.main) and callable(mod.parser)
    ap = mod.parser()
    prog = "python " + (cmd if cmd.startswith("-m") else cmd.split()[0])
    assert ap.prog == prog.split(" (")[0], (ap.prog, prog)
    help_text = ap.format_help()
    assert help_text.startswith(f"usage: {ap.prog}") and "--debug" in help_text
    assert ap.description and "\n" not in ap.description  # the module docstring's first line
    assert "run_command(parser()" in (REPO / (module.replace(".", "/") + ".py")).read_text()


BAD_INPUT = {  # a command line with a missing file: one error line naming it, exit status 2
    "tools/check_data.py": ["--register", "missing.yaml", "x"],
    "tools/make_openworld_split.py": ["--train-json", "missing.json", "--val-json", "missing.json", "--unknown", "a",
                                      "--output", "out"],
    "tools/make_hierarchy.py": ["--categories", "missing.json", "--output", "h.yaml"],
    "tools/plot_training.py": ["missing_run"],
    "tools/demo.py": ["--config-file", "missing.yaml", "--input", "x.png", "--output", "out"],
    "tools/export_model.py": ["--config-file", "missing.yaml", "--output", "out"],
    "tools/tune_mining.py": ["--model", "missing_run"],
    "tools/compare_anomaly_maps.py": ["--model", "missing_run"],
    "-m hyp2former_eval": ["--gt-json", "missing.json", "--gt-folder", "g", "--pred-json", "missing.json",
                           "--pred-folder", "p"],
}


@pytest.mark.parametrize("cmd", sorted(BAD_INPUT))
def test_bad_input_is_one_error_line_and_status_2(cmd, tmp_path):
    args = cmd.split() if cmd.startswith("-m") else [str(REPO / cmd)]
    r = subprocess.run([sys.executable, "-W", "ignore", *args, *BAD_INPUT[cmd]], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), (cmd, r.returncode, r.stderr)
    assert "missing" in lines[0] and "Traceback" not in r.stderr


def test_the_convention_itself_with_a_planted_failure(capsys):
    """run_command: a user error is one line and 2, --debug lets the traceback through, a
    CommandError prints its line and ends with 2, a programming error keeps its traceback."""
    ap = command_parser("python tools/x.py", "Do x.\n\n    python tools/x.py [--n N]\n")
    ap.add_argument("--n", type=int, default=0)

    class Bad(UserInputError, ValueError):
        pass

    def body(args):
        if args.n == 1:
            raise Bad("the file f.json has no 'images'\nsecond line")
        if args.n == 2:
            raise CommandError("refused: a report split")
        if args.n == 3:
            raise KeyError("a bug")
        return 0

    assert run_command(ap, body, ["--n", "0"]) == 0
    assert run_command(ap, body, ["--n", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: the file f.json has no 'images' (traceback: --debug")
    with pytest.raises(Bad):
        run_command(ap, body, ["--n", "1", "--debug"])
    with pytest.raises(SystemExit) as e:
        run_command(ap, body, ["--n", "2"])
    assert e.value.code == 2 and capsys.readouterr().err == "error: refused: a report split\n"
    with pytest.raises(KeyError):
        run_command(ap, body, ["--n", "3"])
    with pytest.raises(SystemExit) as e:
        run_command(ap, body, ["--n", "x"])  # argparse's own usage line
    assert e.value.code == 2
    assert "python tools/x.py [--n N]" in ap.format_help()


@pytest.mark.parametrize("preset", [None, "ACTIVE"])
def test_the_runtime_command_takes_the_tools_thread_policy(preset):
    """``python -m hyp2former_runtime`` sets ``OMP_WAIT_POLICY=PASSIVE`` before its engine loads,
    as the tools do; a value the user set wins."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if preset:
        env["OMP_WAIT_POLICY"] = preset
    code = "import os, hyp2former_runtime.__main__; print(os.environ['OMP_WAIT_POLICY'])"
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == (preset or "PASSIVE")


def test_the_tools_thread_policy_loads_neither_opencv_nor_the_evaluator():
    """``tools/thread_policy.py``, imported first by every tool, sets the policy and imports only
    ``hyp2former_eval.command``: no NumPy, OpenCV, torch or scoring module behind it."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    code = ("import os, sys; sys.path.insert(0, 'tools'); import thread_policy; "
            "print(os.environ['OMP_WAIT_POLICY'], sorted(m for m in ('cv2', 'numpy', 'torch', 'hyp2former_eval.files', "
            "'hyp2former_eval.open_set') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "PASSIVE []"


def _export_folder(root, case: str):
    """An export folder broken one way: ``no_spec``, ``bad_spec`` (not JSON), ``truncated``
    (``network.onnx`` cut short), ``no_postprocess`` (the graph runtime.json names is absent)."""
    import json

    root.mkdir()
    if case == "no_spec":
        return root, "runtime.json"
    if case == "bad_spec":
        (root / "runtime.json").write_text('{"spec_version": 1, "format": ')
        return root, "runtime.json"
    spec = {"spec_version": 1, "format": "onnx",
            "files": {"network": "network.onnx", "postprocess": "postprocess.onnx"}, "input": {},
            "classes": [], "postprocess_outputs": []}
    (root / "runtime.json").write_text(json.dumps(spec))
    (root / "network.onnx").write_bytes(b"\x08\x07\x12\x04onnx" + b"\x00" * 7)  # a protobuf cut short
    if case == "truncated":
        (root / "postprocess.onnx").write_bytes(b"\x08\x07")
        return root, "network.onnx"
    return root, "postprocess.onnx"


@pytest.mark.parametrize("case", ["no_spec", "bad_spec", "truncated", "no_postprocess"])
def test_the_runtime_names_the_broken_file_of_an_export_folder(case, tmp_path):
    """``python -m hyp2former_runtime`` on a broken export folder: one ``error:`` line naming the
    file and the export command, exit status 2; ``--debug`` gives the traceback."""
    folder, name = _export_folder(tmp_path / "export", case)
    image = tmp_path / "x.png"
    import cv2
    import numpy as np

    cv2.imwrite(str(image), np.zeros((8, 8, 3), np.uint8))
    cmd = [sys.executable, "-m", "hyp2former_runtime", str(folder), str(image), "--output", str(tmp_path / "out")]
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), (case, r.returncode, r.stderr)
    assert name in lines[0] and "tools/export_model.py" in lines[0], lines
    dbg = subprocess.run(cmd + ["--debug"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert dbg.returncode != 0 and "Traceback" in dbg.stderr


CONFIG = str(REPO / "configs" / "shapes_ow" / "hyp2former_mnv2.yaml")
# Every command that takes a config: its arguments before the config's overrides, and how it takes them.
CONFIG_COMMANDS = {
    "tools/train_net.py": (["--eval-only"], []),
    "tools/demo.py": (["--input", "x.png", "--output", "out"], ["--opts"]),
    "tools/export_model.py": (["--output", "out"], ["--opts"]),
    "tools/diagnose_mining.py": (["--output", "out"], ["--opts"]),
}


@pytest.mark.parametrize("case", ["zoo_typo", "missing_weights"])
@pytest.mark.parametrize("cmd", sorted(CONFIG_COMMANDS))
def test_a_misspelt_zoo_name_or_missing_weights_is_one_line_before_anything_is_built(cmd, case, tmp_path):
    """``--config-file zoo://shapes_ow/nope`` names the zoo's models; ``MODEL.WEIGHTS missing.pth``
    names the path and the key: one ``error:`` line, exit status 2, no config printed."""
    before, opts_flag = CONFIG_COMMANDS[cmd]
    if case == "zoo_typo":
        args = ["--config-file", "zoo://shapes_ow/nope", *before]
    else:
        args = ["--config-file", CONFIG, *before, *opts_flag, "MODEL.WEIGHTS", "missing.pth"]
    r = subprocess.run([sys.executable, "-W", "ignore", str(REPO / cmd), *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), (cmd, r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stdout.splitlines()) < 5, r.stdout[-2000:]
    if case == "zoo_typo":
        assert "zoo://shapes_ow/nope" in lines[0] and "shapes_ow/hyp2former_mnv2" in lines[0], lines
    else:
        assert "missing.pth" in lines[0] and "MODEL.WEIGHTS" in lines[0], lines


HELP_BLOCKER = """
import runpy, sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"torch", "torchvision", "detectron2", "fvcore"}:
            raise ImportError(f"{name} is blocked in this test")
        return None
sys.meta_path.insert(0, _Block())
shim = sys.argv[1]
sys.argv = [shim, "--help"]
sys.path.insert(0, shim.rsplit("/", 1)[0])
runpy.run_path(shim, run_name="__main__")
"""


@pytest.mark.parametrize("shim", sorted(f"{d}/{p.name}" for d in ("tools", "datasets") for p in (REPO / d).glob("*.py")
                                        if p.name not in NOT_COMMANDS))
def test_every_shim_answers_help_without_torch_or_detectron2(shim):
    """``--help`` prints the command's own options before anything heavy loads
    (``hyp2former_eval.early_help``): with torch and detectron2 blocked, it still answers, the
    text its parser formats; ``--opts ... --help`` is left to the command."""
    r = subprocess.run([sys.executable, "-c", HELP_BLOCKER, shim], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, (shim, r.stderr[-2000:])
    module = re.search(r"^from ([\w.]+) import main$", (REPO / shim).read_text(), flags=re.M).group(1)
    assert r.stdout == importlib.import_module(module).parser().format_help()
    from hyp2former_eval.early_help import help_wanted

    assert help_wanted(["--config-file", "x", "--help"]) and not help_wanted(["--opts", "A", "--help"])


@pytest.mark.parametrize("script", sorted(p.name for p in (REPO / "benchmarks").glob("bench_*.py")))
def test_every_benchmark_answers_help_without_torch_or_detectron2(script):
    """A benchmark builds its parser above its heavy imports (``benchmarks_common.help_first``):
    with torch and detectron2 blocked, ``--help`` prints its options."""
    r = subprocess.run([sys.executable, "-c", HELP_BLOCKER, str(REPO / "benchmarks" / script)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("usage: "), (script, r.stderr[-2000:])
    assert "-h, --help" in r.stdout, r.stdout


def test_train_net_takes_detectron2s_arguments():
    """``tools/train_net.py`` declares detectron2's ``default_argument_parser`` arguments itself
    (for a fast ``--help``): the same options, types and defaults."""
    from detectron2.engine import default_argument_parser

    from hyp2former.engine.train_cli import parser

    ours = {a.dest: a for a in parser()._actions}
    for a in default_argument_parser()._actions:
        if a.dest == "help":
            continue
        assert a.dest in ours, a.dest
        b = ours[a.dest]
        assert (b.option_strings, b.nargs, b.type, b.default, b.const) == (a.option_strings, a.nargs, a.type, a.default,
                                                                          a.const), a.dest
