"""The `synthesize` stage: the synthetic corpus in the real dataset's layout, written to `paths.synthetic`.

    python -m pipeline.stages.synthesize [override ...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import stage_config
from pipeline.data import synthetic

PARAMS = ["seed", "synth", "paths.synthetic", "data.styles", "data.fps"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Generate the corpus (`pipeline.data.synthetic`)."""
    synthetic.run(stage_config(sys.argv[1:] if argv is None else argv, PARAMS))


if __name__ == "__main__":
    main()
