"""Sharing a finished DVC run: commit it, push its outputs to a remote, pull them into a fresh clone."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def env() -> dict:
    """Git identity for the scratch repositories and the test's interpreter as `python` for stage commands."""
    return {**os.environ, "GIT_AUTHOR_NAME": "ci", "GIT_AUTHOR_EMAIL": "ci@localhost", "GIT_COMMITTER_NAME": "ci",
            "GIT_COMMITTER_EMAIL": "ci@localhost", "PYTHONPATH": "",
            "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}


def _run(cmd: list[str], cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=env(), capture_output=True, text=True, timeout=1800)
    assert not check or res.returncode == 0, f"{cmd}: {res.stdout[-2000:]}{res.stderr[-2000:]}"
    return res


def dvc(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    return _run([sys.executable, "-m", "dvc", *args], cwd, check)


def fresh_copy(dest: Path) -> Path:
    """The working tree as a fresh clone holds it (tracked and unignored files), committed in a new repository."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.splitlines()
    for rel in files:
        # the committed baseline of the repository itself stays out: this run records its own
        if (ROOT / rel).is_file() and rel != "dvc.lock" and not rel.startswith(("models/", "reports/")):
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"], ["git", "commit", "-qm", "clone"]):
        _run(cmd, dest)
    return dest


def share_and_pull(repo: Path, remote: Path, clone: Path, targets: list[str]) -> None:
    """Commit the finished run of `repo` (dvc.lock, git-tracked metrics and plots), push its outputs to the
    local remote `remote`, clone the repository into `clone` and pull: nothing is left to reproduce there."""
    dvc("remote", "add", "-d", "lab", str(remote), cwd=repo)
    for cmd in (["git", "add", "-A"], ["git", "commit", "-qm", "a finished run"]):
        _run(cmd, repo)
    dvc("push", *targets, cwd=repo)
    _run(["git", "clone", "-q", str(repo), str(clone)], repo.parent)
    dvc("pull", *targets, cwd=clone)
    status = dvc("status", *targets, cwd=clone)
    assert "Data and pipelines are up to date" in status.stdout, status.stdout
    dry = dvc("repro", "--dry", *targets, cwd=clone)
    assert "Running stage" not in dry.stdout, dry.stdout
