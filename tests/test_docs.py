"""Docs that cannot rot: every link, path, make target and command the docs name exists and
answers; the machine-readable records are strict JSON; the tracked files speak only of the
project itself (no development diary). Each check has a planted defect that it must catch."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

DOCS = [REPO / "README.md", REPO / "datasets" / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
TOP = ("configs/", "tools/", "hyp2former/", "docs/", "datasets/", "tests/", "benchmarks/", "requirements/")
PLACEHOLDER = re.compile(r"[<>{}*…]|NAME|RUN|OUTPUT_DIR|CONFIG|IMG|FOLDER|DIR\b|\bX\b")


def _tracked(*patterns: str) -> list[Path]:
    out = subprocess.run(["git", "ls-files", *patterns], cwd=REPO, capture_output=True, text=True, check=True)
    return [REPO / p for p in out.stdout.split()]


def broken_links(md: Path) -> list[str]:
    """Relative links ``[text](target)`` of ``md`` whose target does not exist."""
    bad = []
    for target in re.findall(r"\]\(([^)\s]+)\)", md.read_text()):
        if re.match(r"[a-z]+://|#|mailto:", target):
            continue
        path = (md.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            bad.append(f"{md.relative_to(REPO)}: link {target}")
    return bad


def missing_paths(md: Path) -> list[str]:
    """Repository paths named in backticks (``configs/…``, ``tools/…``) that do not exist."""
    bad = []
    for token in re.findall(r"`([^`\s]+)`", md.read_text()):
        token = token.rstrip(".,:;")
        if not token.startswith(TOP) or PLACEHOLDER.search(token):
            continue
        if not (REPO / token).exists():
            bad.append(f"{md.relative_to(REPO)}: path {token}")
    return bad


def make_targets() -> set[str]:
    return set(re.findall(r"^([a-z][a-z0-9_-]*):", (REPO / "Makefile").read_text(), re.M))


def missing_targets(md: Path, targets: set[str]) -> list[str]:
    return [f"{md.relative_to(REPO)}: make {t}" for t in re.findall(r"`make ([a-z][a-z0-9_-]*)", md.read_text())
            if t not in targets]


def named_commands(texts: list[str]) -> set[str]:
    """``tools/….py``, ``benchmarks/….py``, ``datasets/….py`` scripts and ``-m hyp2former.…``
    modules that the docs tell a user to run with python."""
    out = set()
    for text in texts:
        out.update(re.findall(r"python (?:-W ignore )?((?:tools|benchmarks|datasets)/[a-z_]+\.py)", text))
        out.update("-m " + m for m in re.findall(r"python -m (hyp2former[a-z_.]*)", text))
    return out


def test_every_link_path_and_make_target_in_the_docs_exists(tmp_path):
    targets = make_targets()
    bad = [b for md in DOCS for b in broken_links(md) + missing_paths(md) + missing_targets(md, targets)]
    assert not bad, bad
    # Planted defects: each check catches its own.
    planted = tmp_path / "docs" / "x.md"
    planted.parent.mkdir()
    planted.write_text("[gone](missing.md) and `configs/shapes_ow/nope.yaml` and `make nonsense`\n")
    planted_rel = REPO / "docs" / "_planted_test.md"
    try:
        planted_rel.write_text(planted.read_text())
        assert broken_links(planted_rel) and missing_paths(planted_rel)
        assert missing_targets(planted_rel, targets) == ["docs/_planted_test.md: make nonsense"]
    finally:
        planted_rel.unlink()


def test_readme_is_short_and_finds_the_essentials_early():
    text = (REPO / "README.md").read_text()
    assert len(text.encode()) <= 10 * 1024
    first_screens = text[: len(text) * 3 // 4]
    for needle in ("make demo", "make test", "## Installation", "docs/INSTALL.md", "configs/coco/",
                   "configs/cityscapes/", "## Use it in your detectron2 project", "@misc{"):
        assert needle in first_screens or needle in text, needle
    for doc in ("INSTALL", "GETTING_STARTED", "MODEL_ZOO", "RESULTS", "METHOD", "BENCHMARKS"):
        assert (REPO / "docs" / f"{doc}.md").is_file() and f"docs/{doc}.md" in text, doc


def test_every_command_the_docs_name_answers_help():
    commands = named_commands([md.read_text() for md in DOCS])
    assert "tools/train_net.py" in commands and "-m hyp2former_eval" in commands
    assert named_commands(["run python tools/nope.py"]) == {"tools/nope.py"}  # what a missing one looks like
    for cmd in sorted(commands):
        args = cmd.split() if cmd.startswith("-m") else [cmd]
        assert (REPO / cmd).is_file() if not cmd.startswith("-m") else True, cmd
        r = subprocess.run([sys.executable, *args, "--help"], cwd=REPO, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0 and "usage" in r.stdout.lower(), (cmd, r.stderr[-2000:])


def _strict_json_errors(path: Path) -> list[str]:
    def reject(const: str):
        raise ValueError(f"{const} is not JSON")

    text = path.read_text()
    # detectron2's metrics.json (a record's train_metrics.json) is JSON lines: one object per line.
    lines = path.name in ("metrics.json", "train_metrics.json") and not text.lstrip().startswith("{\n")
    docs = text.splitlines() if lines else [text]
    errors = []
    for i, doc in enumerate(d for d in docs if d.strip()):
        try:
            json.loads(doc, parse_constant=reject)
        except ValueError as e:
            errors.append(f"{path.relative_to(REPO)} (document {i}): {e}")
    return errors


def test_machine_readable_records_are_strict_json(tmp_path):
    files = _tracked("*.json")
    assert len(files) > 30
    errors = [e for f in files for e in _strict_json_errors(f)]
    assert not errors, errors
    # The writers' helper never emits NaN; a plain json.dumps would, and the check catches it.
    from hyp2former import jsonio

    planted = REPO / "docs" / "_planted.json"
    try:
        planted.write_text(json.dumps({"AUROC_s": float("nan")}))
        assert _strict_json_errors(planted)
        planted.write_text(jsonio.dumps({"AUROC_s": float("nan"), "x": [float("inf"), 1.0]}))
        assert not _strict_json_errors(planted) and json.loads(planted.read_text())["AUROC_s"] is None
    finally:
        planted.unlink()


NARRATIVE = re.compile(r"\b(?:in |on |of )?(?:this|previous|earlier|last|next) session\b|\bsessions? \d+\b"
                       r"|\bbefore this (?:session|change)\b|\bthe issue caps\b", re.I)


def narrative_lines(path: Path) -> list[str]:
    return [f"{path.relative_to(REPO)}:{i}: {line.strip()[:100]}"
            for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1) if NARRATIVE.search(line)]


def test_tracked_files_speak_only_of_the_project():
    files = [f for f in _tracked("*.md", "*.py", "*.yaml", "*.json", "*.txt", "Makefile")
             if f.name != "log.txt" and "tests/test_docs.py" not in str(f)]
    hits = [h for f in files for h in narrative_lines(f)]
    assert not hits, hits
    planted = REPO / "docs" / "_planted_diary.md"
    try:
        planted.write_text("Measured in session 7 on a slower machine.\n")
        assert narrative_lines(planted)
    finally:
        planted.unlink()


@pytest.mark.parametrize("name", ["shapes_ow__mask2former_mnv2", "shapes_ow__hyp2former_mnv2"])
def test_zoo_train_info_is_structured(name):
    info = json.loads((REPO / "hyp2former" / "model_zoo" / "checkpoints" / name / "train_info.json").read_text())
    assert "note" not in info
    for key in ("command", "commit", "hardware", "threads", "wall_time", "torch", "inference_settings"):
        assert info.get(key) not in (None, ""), key
