"""The model's parameter count per module (the command: `python -m pipeline.commands.summary model=zeggs`).

The last line is `total_params N`.
"""
from __future__ import annotations

from torch import nn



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
