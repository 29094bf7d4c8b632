"""Kinds and ranges of the `evaluate` group's numbers, checked by the evaluate stage before it reads anything
(`evaluate.fd.window=abc` is one line naming the key, not a traceback after the first set has loaded)."""
from __future__ import annotations

from typing import Any, Mapping

from pipeline.config_numbers import SEED_MAX, Spec, check_numbers

NUMBERS: dict[str, Spec] = {
    "fd.window": (int, 1, None, False), "fd.stride": (int, 1, None, False),
    "fd.frame_components": (int, 1, None, False), "kinetic_segment_s": (float, 1e-3, None, False),
    "hist_bins": (int, 1, None, False), "hist_upper_percentile": (float, 1e-3, 100, False),
    "beat.sigma": (float, 1e-6, None, False), "beat.smooth": (float, 0, None, False),
    "beat.onset_hop_s": (float, 1e-6, None, False),
    "foot.contact_height": (float, 0, None, False), "foot.contact_vspeed": (float, 0, None, False),
    "style_probe.ridge_alpha": (float, 0, None, False), "style_probe.min_gt_corr": (float, -1, 1, False),
    "figures.dpi": (int, 1, None, False), "figures.pca_window_s": (float, 1e-3, None, False),
    "figures.pc_shift_std": (float, 0, None, False), "figures.pc_demo_seconds": (float, 1e-3, None, False),
    "previews.heldout": (int, 0, None, False), "previews.unseen": (int, 0, None, False),
    "previews.seconds": (float, 1e-3, None, False), "previews.video.fps": (float, 1, None, False),
    "previews.video.height": (int, 64, None, False), "previews.video.gif_fps": (float, 1, None, False),
    "previews.video.gif_width": (int, 16, None, False), "previews.video.gif_seconds": (float, 0, None, True),
    "real_speech.seed": (int, 0, SEED_MAX, False), "real_speech.seeds": (int, 1, None, False),
    "real_speech.min_shift_s": (float, 0, None, False),
}


def check_evaluate_numbers(ecfg: Mapping[str, Any]) -> None:
    """One-line UserError (`evaluate.KEY must be ...`) for the first number of the evaluate config that is wrong."""
    check_numbers(ecfg, NUMBERS, "evaluate")
