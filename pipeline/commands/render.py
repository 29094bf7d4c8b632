"""Render BVH clips side by side to an MP4 (and a GIF) with their audio.

    python -m pipeline.commands.render clips=[gt.bvh,generated.bvh] out=side.mp4 [gif=side.gif seconds=8 ...]

Options: conf/render/default.yaml.
"""
from __future__ import annotations

import logging
import sys
from typing import Sequence

from pipeline.cli import entry_point
from pipeline.config import CONF_DIR, compose, plain
from pipeline.config_numbers import Spec, check_numbers
from pipeline.errors import UserError
from pipeline.render import render

log = logging.getLogger(__name__)

# conf/render/default.yaml's numbers: key -> (kind, lowest, highest, null allowed), pipeline.config_numbers
NUMBERS: dict[str, Spec] = {"fps": (float, 1, None, False), "seconds": (float, 0, None, True),
                            "height": (int, 16, None, False), "gif_fps": (float, 1, None, False),
                            "gif_width": (int, 16, None, False), "gif_seconds": (float, 0, None, True)}


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Render the clips of `clips=` to `out=`."""
    c = plain(compose(sys.argv[1:] if argv is None else argv, config_name="default", config_dir=CONF_DIR / "render"))
    check_numbers(c, NUMBERS, "render")
    clips = c["clips"] if isinstance(c["clips"], list) else [c["clips"]] if c["clips"] else []
    if not clips or not c["out"]:
        raise UserError("give the clips and the video: clips=[a.bvh,b.bvh] out=video.mp4")
    if c["mute"] and c["wav"]:
        raise UserError("mute=true and wav= contradict each other")
    labels = c["labels"] if c["labels"] is None or isinstance(c["labels"], list) else [c["labels"]]
    render([str(p) for p in clips], c["out"], wav=c["wav"], gif=c["gif"], labels=labels, fps=float(c["fps"]),
           seconds=c["seconds"], height=int(c["height"]), gif_fps=float(c["gif_fps"]),
           gif_width=int(c["gif_width"]), gif_seconds=c["gif_seconds"], auto_wav=not c["mute"])
    log.info("wrote %s%s", c["out"], f" and {c['gif']}" if c["gif"] else "")


if __name__ == "__main__":
    main()
