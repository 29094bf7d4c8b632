"""Input validation and level order of ratings files; the CLI's one-line errors with nothing written."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.analysis.conftest import paper_options

from analysis.errors import UserError
from analysis.ratings import level_order, load_runs

ROOT = Path(__file__).resolve().parents[2]
HEADER = "study,dataset,participant,page,system,style,rating\n"


def _design(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    path = tmp_path / "ratings.csv"
    path.write_text(header + "".join(r + "\n" for r in rows))
    return path


def _complete(n: int = 3, systems=("GT", "MM", "ZEGGS", "MG"), pages: int = 2) -> list[str]:
    return [f"nat,ours,P{p},{g},{s},,{(7 * p + 3 * g + 11 * k) % 100}"
            for p in range(n) for g in range(pages) for k, s in enumerate(systems)]


def test_level_order_canonical_or_first_appearance():
    canon = ("GT", "MM", "ZEGGS", "MG")
    assert level_order(["MG", "GT", "ZEGGS", "MM"], canon) == ["GT", "MM", "ZEGGS", "MG"]
    assert level_order(["MG", "GT"], canon) == ["GT", "MG"]
    assert level_order(["MG", "sysX", "GT"], canon) == ["MG", "sysX", "GT"]


def test_pages_are_averaged_and_extra_columns_ignored(tmp_path):
    rows = [r + ",ignored" for r in _complete()]
    path = _design(tmp_path, rows, HEADER.strip() + ",comment\n")
    run = load_runs(path, paper_options())[0]
    assert run.cells.shape == (3, 4, 1) and not run.two_factor
    # P0, GT: pages 0 and 1 rate 0 and 3
    assert run.cells[0, 0, 0] == pytest.approx(1.5)


@pytest.mark.parametrize("mutate, message", [
    (lambda t: t.replace("rating\n", "score\n", 1), "missing column(s): rating"),
    (lambda t: t.replace(",,0\n", ",,abc\n", 1), "is not a finite number"),
    (lambda t: t.replace(",,0\n", ",,inf\n", 1), "is not a finite number"),
    (lambda t: t.replace(",,0\n", ",,\n", 1), "is not a finite number"),
    (lambda t: t + "nat,ours,P0,0,GT,,50\n", "duplicate rating for participant 'P0'"),
    (lambda t: t.replace("nat,ours,P0,0,GT,,", "nat,ours,P0,0,GT,Happy,", 1), "style` filled on some rows"),
    (lambda t: t.replace("nat,ours,P1,0,GT,", ",ours,P1,0,GT,", 1), "empty study"),
    (lambda t: HEADER, "no ratings"),
])
def test_bad_files_raise_one_line_user_errors(tmp_path, mutate, message):
    path = _design(tmp_path, _complete())
    path.write_text(mutate(path.read_text()))
    with pytest.raises(UserError) as err:
        load_runs(path, paper_options())
    assert message in str(err.value) and str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_cell_is_an_error_or_a_listed_exclusion(tmp_path):
    rows = [r for r in _complete(4) if not r.startswith("nat,ours,P2,0,MM") and not r.startswith("nat,ours,P2,1,MM")]
    path = _design(tmp_path, rows)
    with pytest.raises(UserError, match="participant 'P2' .* no rating for cell"):
        load_runs(path, paper_options(incomplete="error"))
    run = load_runs(path, paper_options())[0]
    assert run.excluded == [("P2", "MM")] and run.participants == ["P0", "P1", "P3"]


def test_cli_bad_file_exits_2_with_one_line_and_writes_nothing(tmp_path):
    path = _design(tmp_path, _complete())
    path.write_text(path.read_text().replace(",,0\n", ",,x\n", 1))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "pipeline.commands.analysis", f"ratings={path}", f"out={out}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "not a finite number" in proc.stderr
    assert not out.exists()


def test_package_imports_no_torch_and_only_the_stdlib_plumbing_of_pipeline():
    plumbing = "('pipeline', 'pipeline.errors', 'pipeline.io', 'pipeline.cli', 'pipeline.limits', 'pipeline.locations')"
    code = ("import sys, analysis.write, analysis.simulate, analysis.report, analysis.plots; "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'torch' "
            f"or (m.split('.')[0] == 'pipeline' and m not in {plumbing})]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=120)
