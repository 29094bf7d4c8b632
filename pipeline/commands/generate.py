"""Generate gestures for speech, styled by example clips, embeddings or labels (conf/generate/default.yaml).

    python -m pipeline.commands.generate speech=talk.wav style=happy.bvh out=talk_happy.bvh [temperature=1
        seed=2 samples=3 first_pose=mean frames="250 850" checkpoint=models/all/checkpoint.pt
        style=[a.bvh,b.bvh] weights=[0.7,0.3] | transitions=[0,10] blend_seconds=2
        pca.component=0 pca.amount=2]
    python -m pipeline.commands.generate batch=jobs.csv out_dir=outputs/mine
    python -m pipeline.commands.generate generate=paper checkpoint=imported/checkpoint.pt speech=talk.wav ...

The keys are the generation options, in Hydra's override grammar; `generate=NAME` picks conf/generate/NAME.yaml
(`paper`: the authors' generation). The model and its feature settings come from the checkpoint.
"""
from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Sequence

from omegaconf import DictConfig

from pipeline.cli import entry_point
from pipeline.config import plain, take_args
from pipeline.errors import UserError
from pipeline.generation.batch import run_batch
from pipeline.generation.generator import Generator, generate_options, set_threads

log = logging.getLogger(__name__)


def options(argv: Sequence[str]) -> DictConfig:
    """The generation options of a command line: `generate=NAME` picks the file, the rest overrides it."""
    own, rest = take_args(argv, ["generate"])
    return generate_options(rest, str(own.get("generate", "default")))


def generate_one(g: DictConfig) -> list[Path]:
    """Single-take mode: speech, style and output from the options."""
    if g.speech is None:
        raise UserError("no speech given (speech=talk.wav)")
    if g.out is None:
        raise UserError("no output given (out=result.bvh)")
    if g.style is None:
        raise UserError("no style given (style=clip.bvh, an embedding .npy or a label)")
    gen = Generator(None, g)
    style = plain(g.style)
    results = gen.generate(g.speech, style if isinstance(style, list) else [style], frames=plain(g.frames))
    paths = gen.write(results, g.out, g.speech)
    for p in paths:
        log.info("wrote %s", p)
    return paths


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Generate one take, or every job of `batch=`."""
    g = options(sys.argv[1:] if argv is None else argv)
    set_threads(g.threads)
    if g.batch is not None:
        run_batch(g)
    else:
        generate_one(g)


if __name__ == "__main__":
    main()
