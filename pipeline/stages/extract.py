"""The `extract` stage (`data=zeggs`): the `clean/` folder of the release's split zip into `data.extract_dir`.

    python -m pipeline.stages.extract [override ...]
"""
from __future__ import annotations

import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import stage_config
from pipeline.data.split_zip import extract_clean
from pipeline.errors import UserError

PARAMS = ["data.archive", "data.extract_dir"]


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Extract the archive (`pipeline.data.split_zip`)."""
    data = stage_config(sys.argv[1:] if argv is None else argv, PARAMS).data
    if not data.archive or not data.extract_dir:
        raise UserError("data.archive (PATH/Zeggs_data.zip) and data.extract_dir must be set to extract an archive")
    extract_clean(data.archive, data.extract_dir)


if __name__ == "__main__":
    main()
