"""One place for stages and commands, and DVC tracks what the code reads.

- every dvc.yaml stage runs `python -m pipeline.stages.<its name>`;
- the import closure of that module (read from the source, function-level imports included) lies inside the
  stage's `deps`, so an edit of any file it can run reruns it;
- its `params` are exactly the module's PARAMS, the only keys `stage_config` lets it read;
- the library imports no stage or command, has no import cycle and no function-level import of its own code.
"""
from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pipeline.config import ROOT, stage_config

from tests.stages.closure import closure, module_file

DVC = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
# Function-level imports of project code that remain, with why (none may dodge a cycle of the layout).
LAZY_ALLOWED = {
    # the fuzz targets import each reader only when its target runs, so `python -m pipeline.fuzz` starts fast
    "pipeline/fuzz/targets.py",
    "pipeline/fuzz/corpus.py",
    "pipeline/fuzz/release.py",
}


def _body(name: str) -> dict:
    stage = DVC[name]
    return stage.get("do", stage)


def _module(name: str) -> str:
    cmd = _body(name)["cmd"].split()
    assert cmd[:2] == ["python", "-m"], f"stage {name}: {cmd}"
    return cmd[2]


@pytest.mark.parametrize("name", sorted(DVC))
def test_stage_runs_the_module_named_as_it(name) -> None:
    assert _module(name) == f"pipeline.stages.{name}"
    assert (ROOT / "pipeline" / "stages" / f"{name}.py").is_file()


@pytest.mark.parametrize("name", sorted(DVC))
def test_import_closure_is_in_the_deps(name) -> None:
    deps = [d for d in _body(name).get("deps", []) if "${" not in d]
    missing = []
    for path in sorted(closure(ROOT, _module(name))):
        if not any(path == Path(d) or Path(d) in path.parents for d in deps):
            missing.append(str(path))
    assert not missing, f"stage {name} can import {missing} but does not list it in its deps (dvc.yaml)"


def test_closure_follows_function_level_and_from_imports(tmp_path) -> None:
    pkg = tmp_path / "pipeline"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from pipeline.sub import b\n")
    (pkg / "sub" / "b.py").write_text("import os\nfrom pipeline import c\n")
    (pkg / "c.py").write_text("")
    (pkg / "unused.py").write_text("")
    got = {str(p) for p in closure(tmp_path, "pipeline.a")}
    assert got == {"pipeline/__init__.py", "pipeline/a.py", "pipeline/sub/__init__.py", "pipeline/sub/b.py",
                   "pipeline/c.py"}


@pytest.mark.parametrize("name", sorted(DVC))
def test_params_are_the_keys_the_stage_reads(name) -> None:
    declared = _body(name).get("params", [])
    assert declared == importlib.import_module(_module(name)).PARAMS, f"stage {name}: dvc.yaml params != PARAMS"


def test_a_stage_cannot_read_an_undeclared_key() -> None:
    cfg = stage_config([], ["seed", "train.iters"])
    assert cfg.seed == 1234 and cfg.train.iters == 600
    with pytest.raises(Exception, match="model"):
        cfg.model  # noqa: B018 - params.yaml has it, the stage did not declare it
    with pytest.raises(Exception, match="batch_size"):
        cfg.train.batch_size  # noqa: B018


def test_a_short_stage_run_reads_only_its_params(tmp_path) -> None:
    """The simulate_ratings stage end to end on its declared params alone (params.yaml cut down to them)."""
    env = {"PYTHONPATH": str(ROOT), "PATH": str(Path(sys.executable).parent)}
    run = subprocess.run([sys.executable, "-m", "pipeline.stages.simulate_ratings", f"paths.ratings={tmp_path}"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "simulated.csv").stat().st_size > 0


def _library_files() -> list[Path]:
    files = sorted((ROOT / "pipeline").rglob("*.py")) + sorted((ROOT / "analysis").rglob("*.py"))
    return [p for p in files if p.relative_to(ROOT).parts[1:2] not in (("stages",), ("commands",))]


def _imports(path: Path, top_level_only: bool) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = []
    for node in nodes:
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out += [(node.module, node.lineno)] + [(f"{node.module}.{a.name}", node.lineno) for a in node.names]
    return [(n, line) for n, line in out if n.split(".")[0] in ("pipeline", "analysis")]


def test_the_library_imports_no_stage_and_no_command() -> None:
    bad = [f"{p.relative_to(ROOT)}:{line} {name}" for p in _library_files() for name, line in _imports(p, False)
           if name.startswith(("pipeline.stages", "pipeline.commands"))]
    assert not bad, bad


def test_no_function_level_import_of_project_code() -> None:
    bad = []
    for p in _library_files():
        rel = str(p.relative_to(ROOT))
        if rel in LAZY_ALLOWED:
            continue
        top = set(_imports(p, True))
        bad += [f"{rel}:{line} {name}" for name, line in _imports(p, False) if (name, line) not in top]
    assert not bad, f"function-level imports of project code (import at the top; a cycle means a layering bug): {bad}"


def test_no_import_cycles() -> None:
    """Module-level imports between project modules form no cycle."""
    graph: dict[str, set[str]] = {}
    for p in sorted((ROOT / "pipeline").rglob("*.py")) + sorted((ROOT / "analysis").rglob("*.py")):
        rel = p.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        deps = set()
        for imported, _ in _imports(p, True):
            f = module_file(ROOT, imported)
            if f is not None:
                r = f.relative_to(ROOT).with_suffix("")
                deps.add(".".join(r.parts[:-1] if r.name == "__init__" else r.parts))
        graph[name] = deps - {name}
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
