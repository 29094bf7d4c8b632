"""Hostile files are data, never code: every torch.load and np.load of the package refuses pickled code (checked
in the source, so a new loader cannot forget it), and training's resume loader refuses a `__reduce__` payload
without running it (generation's and the importer's: tests/fuzz/test_fuzz_cli.py, tests/model/test_importer.py)."""
from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest
import torch

from pipeline.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("pipeline", "analysis")


def _calls(name: str) -> list[tuple[Path, ast.Call]]:
    """Every call `X.load(...)` where X is `name` (torch / np), in the package sources."""
    out = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load"
                        and isinstance(node.func.value, ast.Name) and node.func.value.id == name):
                    out.append((path, node))
    return out


def _keyword(call: ast.Call, key: str):
    return next((k.value for k in call.keywords if k.arg == key), None)


def test_every_torch_load_is_weights_only():
    calls = _calls("torch")
    assert len(calls) >= 3  # generation's, the importer's and training's loaders at least
    for path, call in calls:
        value = _keyword(call, "weights_only")
        assert isinstance(value, ast.Constant) and value.value is True, f"{path}:{call.lineno}"


def test_no_np_load_allows_pickles():
    calls = _calls("np")
    assert calls
    for path, call in calls:
        value = _keyword(call, "allow_pickle")
        assert value is None or (isinstance(value, ast.Constant) and value.value is False), f"{path}:{call.lineno}"


class _Payload:
    """Unpickling this runs `os.mkdir(marker)`: what a hostile checkpoint would do with a shell command."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def test_resuming_from_a_checkpoint_with_a_payload_refuses_it_unrun(tmp_path):
    from pipeline.generation.checkpoint import read_checkpoint

    marker = tmp_path / "payload_ran"
    path = tmp_path / "checkpoint.pt"
    torch.save({"model": {"w": torch.zeros(2)}, "iteration": 3, "optimizer": _Payload(marker)}, path)
    with pytest.raises(UserError, match="cannot read checkpoint") as err:
        read_checkpoint(path)  # training resumes through this reader
    assert str(path) in str(err.value) and not marker.exists()
    torch.load(path, weights_only=False)  # the payload is live: an unrestricted load runs it
    assert marker.is_dir()
