"""`.ci/run` runs the README's test command, and the tests it leaves out are the ones the README names."""
from __future__ import annotations

import re
import subprocess
import sys

from pipeline.config import ROOT


def _readme_test_command() -> str:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"Run the tests .*?```bash\n(.*?)\n```", text, flags=re.S)
    assert block, "README has no 'Run the tests' command block"
    return block.group(1).split("&&")[-1].strip()


def test_ci_runs_the_readme_test_command() -> None:
    command = _readme_test_command()
    assert command.startswith("python -m pytest")
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert command in lines


def test_ci_leaves_out_only_the_heavy_kill_test() -> None:
    """The selection CI makes: the one `heavy` test (the every-stage kill run) and nothing else."""
    marked = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "tests").rglob("test_*.py")
                    if re.search(r"^\s*(@pytest\.mark\.heavy|pytestmark\b.*heavy)", p.read_text(), flags=re.M))
    assert marked == ["tests/stages/test_fault_kill.py"]

    def collect(*marks: str) -> set[str]:
        out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                              "-n", "0", *marks, marked[0]], cwd=ROOT, capture_output=True, text=True)
        assert out.returncode in (0, 5), out.stdout[-2000:] + out.stderr[-2000:]  # 5: nothing selected
        return {ln for ln in out.stdout.splitlines() if "::" in ln}

    assert collect() - collect("-m", "not heavy") == {
        "tests/stages/test_fault_kill.py::test_every_stage_killed_at_a_random_moment_recovers_to_identical_outputs"}
