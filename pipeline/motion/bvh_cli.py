"""CLI: `python -m pipeline.motion.bvh_cli IN OUT [--fps N] [--precision D]` (console script `zeggs-bvh`):
read a BVH, optionally resample it, write it back."""
from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.cli import entry_point
from pipeline.errors import UserError
from pipeline.motion.bvh import read_bvh, write_bvh
from pipeline.motion.resample import resample

log = logging.getLogger(__name__)


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Read a BVH, optionally resample it to --fps, and write it back."""
    parser = argparse.ArgumentParser(prog="python -m pipeline.motion.bvh_cli", description=main.__doc__)
    parser.add_argument("input", type=Path, help="BVH file to read")
    parser.add_argument("output", type=Path, help="BVH file to write")
    parser.add_argument("--fps", type=float, default=None, help="resample to this frame rate")
    parser.add_argument("--precision", type=int, default=6, help="decimals of the channel values (default 6)")
    args = parser.parse_args(argv)
    if args.fps is not None and not (np.isfinite(args.fps) and args.fps > 0):
        raise UserError(f"--fps must be a positive number, got {args.fps}")
    if not 0 <= args.precision <= 15:
        raise UserError(f"--precision must be 0..15, got {args.precision}")
    bvh = read_bvh(args.input)
    log.info("read %s: %d joints, %d frames at %.3f fps", args.input, len(bvh.names), bvh.n_frames, bvh.fps)
    if args.fps is not None:
        bvh = resample(bvh, args.fps)
        log.info("resampled to %d frames at %g fps", bvh.n_frames, args.fps)
    write_bvh(args.output, bvh, args.precision)
    log.info("wrote %s", args.output)


if __name__ == "__main__":
    main()
