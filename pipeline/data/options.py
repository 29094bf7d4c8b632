"""Kinds and ranges of the numbers that the data stages read (the `seed`, `data`, `audio`, `features` and
`synth` groups), checked by `pipeline.config.stage_config` for the keys a stage reads, before anything is read:
`audio.sample_rate=abc` or `synth.take_seconds=[0]` is one line naming the key, not a traceback in a worker.

Keys ending in `[]` are lists whose every element has the spec, and the lists of RANGES are [low, high] pairs
that a value is drawn between; the worker counts keep their own check (`pipeline.workers.worker_count`).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from pipeline.config_numbers import MISSING, SEED_MAX, Spec, lookup, number_problem
from pipeline.errors import UserError

NUMBERS: dict[str, Spec] = {
    "seed": (int, 0, SEED_MAX, False),
    "data.fps": (float, 1e-3, None, False),
    "data.max_audio_shortfall_s": (float, 0, None, False),
    "data.max_offset_diff_cm": (float, 0, None, False),
    "audio.sample_rate": (int, 1000, 768000, False),
    "audio.loudness_lufs": (float, None, 0, False),
    "audio.n_fft": (int, 2, None, False),
    "audio.hop_length": (int, 1, None, False),
    "audio.n_mels": (int, 1, None, False),
    "audio.fmin": (float, 0, None, False),
    "audio.fmax": (float, 1e-3, None, False),
    "audio.min_amplitude": (float, 1e-30, None, False),
    "audio.db_range": (float, 1e-3, None, False),
    "features.stats_trim": (int, 0, None, False),
    "features.gaze_distance": (float, 1e-3, None, False),
    "features.speed_ratios[]": (float, 1e-3, None, False),
    "synth.takes_per_style": (int, 1, None, False),
    "synth.heldout_per_style": (int, 0, None, False),
    "synth.take_seconds[]": (float, 1e-3, None, False),
    "synth.sample_rate": (int, 8000, 768000, False),
}
RANGES = ("synth.take_seconds",)


def _under(key: str, selected: Sequence[str]) -> bool:
    """Whether the option `key` is one of the `selected` keys or inside one of their groups."""
    return any(key == s or key.startswith(s + ".") for s in selected)


def check_data_numbers(values: Mapping[str, Any], selected: Sequence[str]) -> None:
    """One-line UserError for the first number of NUMBERS under the `selected` keys of the resolved config
    `values` that breaks its spec (a list key: its first bad element), or for an inconsistent audio setting."""
    for key, spec in NUMBERS.items():
        name = key.removesuffix("[]")
        if not _under(name, selected):
            continue
        value = lookup(values, name)
        if value is MISSING:
            continue
        if key.endswith("[]"):
            if not isinstance(value, (list, tuple)):
                raise UserError(f"{name} must be a list of numbers, got {value!r}")
            problems = [number_problem(f"{name}[{i}]", v, spec) for i, v in enumerate(value)]
            if name in RANGES and not any(problems) and (len(value) != 2 or value[0] > value[1]):
                problems = [f"{name} must be a range [low, high] with low <= high, got {list(value)}"]
        else:
            problems = [number_problem(name, value, spec)]
        for problem in problems:
            if problem:
                raise UserError(problem)
    if _under("audio.fmax", selected) and "audio" in values:
        audio = values["audio"]
        if audio["fmin"] >= audio["fmax"]:
            raise UserError(f"audio.fmin ({audio['fmin']}) must be below audio.fmax ({audio['fmax']})")
        if audio["fmax"] > audio["sample_rate"] / 2:
            raise UserError(f"audio.fmax ({audio['fmax']}) must be at most half audio.sample_rate "
                            f"({audio['sample_rate']})")
        if audio["hop_length"] > audio["n_fft"]:
            raise UserError(f"audio.hop_length ({audio['hop_length']}) must be at most audio.n_fft ({audio['n_fft']})")
