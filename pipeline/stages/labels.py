"""The `labels` stage: the style-label table of a trained variant, `paths.models`/<variant>/style_labels.npz.

    python -m pipeline.stages.labels variant=all [override ...]
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import stage_config, take_args
from pipeline.errors import UserError
from pipeline.generation.labels import build

PARAMS = ["generate.label_window", "paths.models", "paths.processed"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Encode the training clips with the variant's model (`pipeline.generation.labels`)."""
    own, rest = take_args(sys.argv[1:] if argv is None else argv, ["variant"])
    if not isinstance(own.get("variant"), str):
        raise UserError("say which trained variant to label: variant=all or variant=no_oration")
    cfg = stage_config(rest, PARAMS)
    build(Path(cfg.paths.models) / own["variant"] / "checkpoint.pt", Path(cfg.paths.processed) / "features",
          int(cfg.generate.label_window))


if __name__ == "__main__":
    main()
