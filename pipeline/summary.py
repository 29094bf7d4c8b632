"""Print the model's parameter count per module: `python -m pipeline.summary model=zeggs [n_joints=...]`.

The last line is `total_params N`.
"""
from __future__ import annotations

import sys
from typing import Sequence

from torch import nn

from pipeline.cli import entry_point
from pipeline.config import compose


def count_params(module: nn.Module) -> int:
    """Number of parameters (trainable or not) of a module."""
    return sum(p.numel() for p in module.parameters())


def summary_lines(model: nn.Module, depth: int = 2) -> list[str]:
    """`name count` lines for every submodule down to `depth`, then `total_params N`."""
    lines = []

    def walk(module: nn.Module, prefix: str, level: int) -> None:
        for name, child in module.named_children():
            n = count_params(child)
            if n == 0:
                continue
            full = f"{prefix}{name}"
            lines.append(f"{'  ' * level}{full} {n}")
            if level + 1 < depth:
                walk(child, full + ".", level + 1)

    walk(model, "", 0)
    lines.append(f"total_params {count_params(model)}")
    return lines


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """Compose the config with the given Hydra overrides and print the model summary."""
    from pipeline.model.zeggs import build_model

    cfg = compose(list(sys.argv[1:] if argv is None else argv))
    print("\n".join(summary_lines(build_model(cfg.model))))


if __name__ == "__main__":
    main()
