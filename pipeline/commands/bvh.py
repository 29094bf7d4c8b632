"""Read a BVH, optionally resample it, and write it back.

    python -m pipeline.commands.bvh input=IN.bvh output=OUT.bvh [fps=30] [precision=6]

Options: conf/bvh/default.yaml.
"""
from __future__ import annotations

import logging
import math
import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import CONF_DIR, compose
from pipeline.errors import UserError
from pipeline.motion.bvh import read_bvh, write_bvh
from pipeline.motion.resample import resample

log = logging.getLogger(__name__)


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Convert `input=` into `output=`."""
    c = compose(sys.argv[1:] if argv is None else argv, config_name="default", config_dir=CONF_DIR / "bvh")
    if not c.input or not c.output:
        raise UserError("give the files: input=IN.bvh output=OUT.bvh")
    fps = None if c.fps is None else float(c.fps)
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise UserError(f"fps must be a positive number, got {c.fps}")
    if not isinstance(c.precision, int) or not 0 <= c.precision <= 15:
        raise UserError(f"precision must be an integer 0..15, got {c.precision}")
    bvh = read_bvh(c.input)
    log.info("read %s: %d joints, %d frames at %.3f fps", c.input, len(bvh.names), bvh.n_frames, bvh.fps)
    if fps is not None:
        bvh = resample(bvh, fps)
        log.info("resampled to %d frames at %g fps", bvh.n_frames, fps)
    write_bvh(c.output, bvh, c.precision)
    log.info("wrote %s", c.output)


if __name__ == "__main__":
    main()
