"""The pipeline's import structure, checked on the source (ast): no stage module imports another
stage module or the orchestrator, lazily or not; only pipeline/run.py imports the stages."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from rspose.stages.artifacts import STAGES

PIPELINE = Path(__file__).resolve().parents[1] / "pipeline"
ORCHESTRATORS = {"run"}  # the only module that may import the stage modules


def imported_pipeline_modules(path: Path) -> set[str]:
    """Names of the ``pipeline`` submodules that the file imports, at any depth of the code."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "pipeline" and len(parts) > 1:
                    out.add(parts[1])
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level > 0:  # relative: from . import x / from .x import y
                if mod:
                    out.add(mod.split(".")[0])
                else:
                    out.update(a.name for a in node.names)
            elif mod == "pipeline":
                out.update(a.name for a in node.names)
            elif mod.startswith("pipeline."):
                out.add(mod.split(".")[1])
    return out


def test_the_checker_sees_lazy_relative_and_absolute_imports(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("import pipeline.map\nfrom . import features\ndef g():\n    from .match import load\n"
                 "    from pipeline import localize\n    from pipeline.run import run_pipeline\n")
    assert imported_pipeline_modules(f) == {"map", "features", "match", "localize", "run"}


@pytest.mark.parametrize("path", sorted(PIPELINE.glob("*.py")), ids=lambda p: p.name)
def test_no_stage_imports_another_stage_or_the_orchestrator(path):
    name = path.stem
    imported = imported_pipeline_modules(path)
    if name in ORCHESTRATORS:
        return
    stages = imported & set(STAGES)
    assert not stages, f"pipeline/{path.name} imports the stage module(s) {sorted(stages)}; only run.py may"
    if name in STAGES:
        reached = reachable(name, path.parent)
        bad = reached & (set(STAGES) | ORCHESTRATORS)
        assert not bad, f"stage pipeline/{path.name} reaches {sorted(bad)} through {sorted(reached)} (an import circle)"


def reachable(name: str, folder: Path) -> set[str]:
    """The pipeline modules that ``name`` imports, directly or through other pipeline modules."""
    seen: set[str] = set()
    todo = [name]
    while todo:
        for m in imported_pipeline_modules(folder / f"{todo.pop()}.py"):
            if m not in seen and (folder / f"{m}.py").exists():
                seen.add(m)
                todo.append(m)
    return seen


def test_every_stage_has_a_module():
    assert {p.stem for p in PIPELINE.glob("*.py")} >= set(STAGES)


@pytest.mark.parametrize("target,preset", [("measure-floors", "diag"), ("dataset", "default")])
def test_make_variables_do_not_shadow_each_other(target, preset):
    """Each target that takes PRESET gets its own default, whatever order the mk/ files load in."""
    import shutil
    import subprocess

    if shutil.which("make") is None:
        pytest.skip("make not installed")
    r = subprocess.run(["make", "-n", "-o", ".venv/.installed", target], cwd=PIPELINE.parent,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"--preset {preset} " in r.stdout, r.stdout
