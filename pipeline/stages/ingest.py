"""The `ingest` stage: validate the raw takes; `paths.processed`/manifest.csv and offset_spread.csv.

    python -m pipeline.stages.ingest [override ...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import plain, stage_config
from pipeline.data import ingest

PARAMS = ["data", "paths.processed"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Validate and write the manifest (`pipeline.data.ingest`)."""
    ingest.run(plain(stage_config(sys.argv[1:] if argv is None else argv, PARAMS)))


if __name__ == "__main__":
    main()
