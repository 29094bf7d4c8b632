"""The `features` stage: pose features a/y, speech features and statistics, `paths.processed`/features/.

    python -m pipeline.stages.features [override ...]
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import plain, stage_config
from pipeline.data import featurize

PARAMS = ["audio", "features", "data.fps", "paths.processed", "paths.scratch", "paths.scratch_min_free_mb"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Featurize every take of the manifest (`pipeline.data.featurize`)."""
    cfg = plain(stage_config(sys.argv[1:] if argv is None else argv, PARAMS))
    processed = Path(cfg["paths"]["processed"])
    featurize.build(cfg, processed / "manifest.csv", processed / "features")


if __name__ == "__main__":
    main()
