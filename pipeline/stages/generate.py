"""The generate@<set> stages: the evaluation's output sets, `paths.outputs`/<set>/ (BVH, WAV, embeddings,
manifest.csv); the sets are `generate.stage.sets` (`pipeline.generation.sets` says what each holds).

    python -m pipeline.stages.generate set=heldout|unseen [override ...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import stage_config, take_args
from pipeline.errors import UserError
from pipeline.generation.generator import set_threads
from pipeline.generation.sets import run

PARAMS = ["seed", "generate", "paths.processed", "paths.models", "paths.outputs"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Generate one output set with the model its set names."""
    own, rest = take_args(sys.argv[1:] if argv is None else argv, ["set"])
    cfg = stage_config(rest, PARAMS)
    sets = cfg.generate.stage.sets
    if own.get("set") not in sets:
        raise UserError(f"say which output set to generate: set={' or set='.join(sets)}")
    set_threads(cfg.generate.threads)
    run(own["set"], cfg)


if __name__ == "__main__":
    main()
