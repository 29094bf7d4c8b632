"""`python -m pipeline.fuzz --minutes N [--targets a,b] [--seed S] [--out tests/fuzz_regressions]`.

Mutates the targets' seed files for N minutes, each target getting an equal share of the time (one seeded RNG
per target, so each target's inputs can be repeated) and
writes every input that breaks a reader's contract to OUT/<target>/<sha1>.<suffix>, with the finding
beside it (.txt); tests/fuzz/test_fuzz.py replays that folder. Prints one `key=value` summary line per target.
"""
from __future__ import annotations

import argparse
import hashlib
import logging
import random
import tempfile
import time
from pathlib import Path
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.errors import UserError
from pipeline.fuzz.mutate import RandomChooser
from pipeline.fuzz.targets import TARGETS, Finding, make_input, run_case, warm

ROOT = Path(__file__).resolve().parents[2]
REGRESSIONS = ROOT / "tests" / "fuzz_regressions"


def save_finding(out: Path, target: str, suffix: str, raw: bytes, message: str) -> Path:
    """Write a crashing input (named by its hash, so a repeat overwrites itself) and its finding."""
    folder = out / target
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{hashlib.sha1(raw).hexdigest()[:16]}{suffix}"
    path.write_bytes(raw)
    path.with_name(path.name + ".txt").write_text(message + "\n")
    return path


def fuzz(minutes: float, targets: Sequence[str], seed: int, out: Path, time_bound_s: float) -> dict[str, dict]:
    """Run the fuzzer; returns per target the cases tried, findings and seconds spent."""
    # one seeded chooser per target: its sequence of inputs repeats whatever the others cost
    choosers = {t: RandomChooser(random.Random(f"{seed}:{t}")) for t in targets}
    stats = {t: {"cases": 0, "findings": 0, "seconds": 0.0} for t in targets}
    for name in targets:
        warm(TARGETS[name])
    end = time.monotonic() + 60.0 * minutes
    with tempfile.TemporaryDirectory(prefix="fuzz.") as tmp:
        while time.monotonic() < end:
            # equal time, not equal counts: a BVH read takes a millisecond, a params.yaml override a second
            name = min(targets, key=lambda t: (stats[t]["seconds"], stats[t]["cases"]))
            target = TARGETS[name]
            t0 = time.monotonic()  # the target's time includes making its input (a release: a few torch.saves)
            raw = make_input(target, choosers[name])
            path = Path(tmp) / f"input{target.suffix}"
            path.write_bytes(raw)
            try:
                run_case(target, path, time_bound_s)
            except Finding as finding:
                saved = save_finding(out, name, target.suffix, raw, str(finding))
                stats[name]["findings"] += 1
                print(f"finding: {saved}: {str(finding).splitlines()[0]}", flush=True)
            stats[name]["cases"] += 1
            stats[name]["seconds"] += time.monotonic() - t0
    return stats


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Fuzz the readers for --minutes and save crashing inputs as regression cases."""
    ap = argparse.ArgumentParser(prog="python -m pipeline.fuzz", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, required=True)
    ap.add_argument("--targets", default=",".join(TARGETS), help=f"comma-separated, of {', '.join(TARGETS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REGRESSIONS, help="folder of regression cases")
    ap.add_argument("--time-bound", type=float, default=20.0, help="seconds one read may take")
    args = ap.parse_args(argv)
    logging.getLogger().setLevel(logging.ERROR)  # the readers' info lines would drown the findings
    names = [t.strip() for t in args.targets.split(",") if t.strip()]
    unknown = [t for t in names if t not in TARGETS]
    if unknown or not names:
        raise UserError(f"unknown target(s) {unknown}; known: {', '.join(TARGETS)}")
    if not args.minutes > 0:
        raise UserError(f"--minutes must be positive, got {args.minutes}")
    t0 = time.monotonic()
    stats = fuzz(args.minutes, names, args.seed, args.out, args.time_bound)
    for name, s in stats.items():
        print(f"{name}: cases={s['cases']} findings={s['findings']} seconds={s['seconds']:.0f}")
    total = sum(s["findings"] for s in stats.values())
    print(f"fuzz_minutes={(time.monotonic() - t0) / 60:.1f} cases={sum(s['cases'] for s in stats.values())} "
          f"findings={total}")
    if total:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
