"""Print the model's parameter count per module; the last line is `total_params N`.

    python -m pipeline.commands.summary model=zeggs [model.n_joints=...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import compose
from pipeline.model.zeggs import build_model
from pipeline.summary import summary_lines


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Compose conf/ with the overrides and print the summary of its `model`."""
    cfg = compose(sys.argv[1:] if argv is None else argv)
    print("\n".join(summary_lines(build_model(cfg.model))))


if __name__ == "__main__":
    main()
