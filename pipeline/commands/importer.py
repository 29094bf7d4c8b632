"""Import the authors' released ZeroEGGS v1 model into a checkpoint of this project.

    python -m pipeline.commands.importer release=DIR out=DIR [override ...]

The checkpoint (`out/checkpoint.pt`) gets the release's weights and the model, audio and pose feature
settings of `experiment=paper` (the authors' pipeline in conf/), which generation then uses.
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import compose, plain, take_args
from pipeline.errors import UserError
from pipeline.model.release import import_release


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Convert `release=` into `out=`/checkpoint.pt."""
    own, rest = take_args(sys.argv[1:] if argv is None else argv, ["release", "out"])
    if not isinstance(own.get("release"), str) or not isinstance(own.get("out"), str):
        raise UserError("usage: python -m pipeline.commands.importer release=DIR out=DIR")
    cfg = plain(compose(["experiment=paper", *rest]))
    print(import_release(own["release"], own["out"], cfg["model"], cfg))


if __name__ == "__main__":
    main()
