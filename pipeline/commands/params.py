"""Write params.yaml, the composition of conf/ that `dvc repro` runs and DVC records.

    python -m pipeline.commands.params [override ...]      # e.g. data=zeggs, train.iters=100

(`dvc exp run -S ...` composes it the same way through DVC's Hydra integration.)
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import PARAMS, write_params


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Compose conf/ with the overrides into params.yaml."""
    write_params(PARAMS, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    main()
