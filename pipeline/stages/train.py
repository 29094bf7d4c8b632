"""The `train` stage: one model per variant, `train.out_dir`/<variant>/ (checkpoint, stats, takes, metrics,
loss table).

    python -m pipeline.stages.train variant=all [override ...]             # one variant
    python -m pipeline.stages.train variant=all,no_oration [override ...]  # several, train.jobs at once
    python -m pipeline.stages.train variant=all model=zeggs train=paper    # the paper's model (config groups)
    torchrun --nproc-per-node N -m pipeline.stages.train variant=all       # DistributedDataParallel

Several variants run as one process each, exactly as `variant=<name>` alone.
"""
from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from typing import Sequence

import torch.distributed as dist

from pipeline.cli import entry_point
from pipeline.config import stage_config, take_args
from pipeline.errors import UserError
from pipeline.model.training import BAR_ENV, check_train_numbers, train

log = logging.getLogger(__name__)

PARAMS = ["seed", "model", "train", "audio", "features"]


def train_variants(variants: Sequence[str], overrides: Sequence[str], jobs: int) -> int:
    """Train each variant in its own process (exactly as `variant=NAME` alone), up to `jobs` at once.

    Each process keeps its own `train.threads`, so on a 2-core CPU two one-thread variants take the time
    of one. Returns the first non-zero exit status (the others are stopped, checkpointing), else 0.
    """
    pending, running, code = list(variants), {}, 0
    # SIGTERM is passed on, each child checkpoints and exits; Ctrl-C already reaches the children (one process
    # group), so here it only keeps this process waiting for their checkpoints instead of leaving them orphaned.
    old = {signal.SIGTERM: signal.signal(signal.SIGTERM, lambda signum, frame: [p.send_signal(signum)
                                                                               for p in running.values()]),
           signal.SIGINT: signal.signal(signal.SIGINT, lambda signum, frame: pending.clear())}
    try:
        while pending or running:
            while pending and len(running) < max(1, jobs) and not code:
                name = pending.pop(0)
                env = dict(os.environ, **{BAR_ENV: str(len(running))})
                running[name] = subprocess.Popen([sys.executable, "-m", "pipeline.stages.train", f"variant={name}",
                                                  *overrides],
                                                 env=env)
            time.sleep(0.2)
            for name, proc in list(running.items()):
                rc = proc.poll()
                if rc is None:
                    continue
                del running[name]
                if rc and not code:
                    code = rc
                    log.error("training %s failed (exit status %d); stopping the others", name, rc)
                    pending.clear()
                    for other in running.values():
                        other.terminate()
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)
    return code


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Train the variants of `variant=` (`pipeline.model.training`)."""
    own, overrides = take_args(sys.argv[1:] if argv is None else argv, ["variant"])
    cfg = stage_config(overrides, PARAMS)
    check_train_numbers(cfg.train)
    variant = own.get("variant")
    if variant is None:
        raise UserError("give the variant to train: variant=all or variant=no_oration")
    names = [str(v) for v in variant] if isinstance(variant, list) else [str(variant)]
    unknown = [v for v in names if v not in cfg.train.variants]
    if unknown:
        raise UserError(f"unknown variant {unknown[0]!r}; configured: {', '.join(cfg.train.variants)}")
    if len(names) > 1:
        code = train_variants(names, overrides, int(cfg.train.jobs))
        if code:
            raise SystemExit(code)
        return
    try:
        train(cfg, names[0])
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


if __name__ == "__main__":
    main()
