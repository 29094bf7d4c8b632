"""The `evaluate` stage: metrics of the output sets, style following, figures and previews, `paths.reports`/.

    python -m pipeline.stages.evaluate [override ...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import plain, stage_config
from pipeline.evaluation.suite import run

PARAMS = ["evaluate", "generate", "features", "audio", "data.fps", "data.unseen_style", "data.raw_dir", "paths"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Run the evaluation suite (`pipeline.evaluation.suite`)."""
    run(plain(stage_config(sys.argv[1:] if argv is None else argv, PARAMS)))


if __name__ == "__main__":
    main()
