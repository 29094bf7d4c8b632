"""Kinds and ranges of the numbers that the data stages read (the `seed`, `data`, `audio`, `features` and
`synth` groups), checked by `pipeline.config.stage_config` for the keys a stage reads, before anything is read:
`audio.sample_rate=abc` or `synth.take_seconds=[0]` is one line naming the key, not a traceback in a worker.

Keys ending in `[]` are lists whose every element has the spec, and the lists of RANGES are [low, high] pairs
that a value is drawn between; the worker counts keep their own check (`pipeline.workers.worker_count`).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from pipeline.config_numbers import MISSING, SEED_MAX, Spec, lookup, number_problem, raise_first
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
    "data.replica.take_seconds[]": (float, 1e-3, None, False),   # data=zeggs: `python -m pipeline.data.replica`
    "data.replica.session_offset_cm": (float, None, None, False),
    "synth.takes_per_style": (int, 1, None, False),
    "synth.heldout_per_style": (int, 0, None, False),
    "synth.take_seconds[]": (float, 1e-3, None, False),
    "synth.sample_rate": (int, 8000, 768000, False),
    # The synthetic voice and motion (conf/synth): bounds where a draw stops meaning anything (a zero-length
    # syllable never ends a phrase, a probability above 1, a knee that reaches past the leg's length).
    "synth.acoustic_onset.sample_rate": (int, 1000, 768000, False),
    "synth.acoustic_onset.hop_s": (float, 1e-5, None, False),
    "synth.acoustic_onset.window_s[]": (float, None, None, False),
    "synth.acoustic_onset.stroke_lag_s": (float, None, None, False),
    "synth.speech.lead_in_s[]": (float, 0, None, False),
    "synth.speech.lead_out_s[]": (float, 0, None, False),
    "synth.speech.syllable_s[]": (float, 1e-3, None, False),
    "synth.speech.stress_lengthening": (float, 1e-3, None, False),
    "synth.speech.syllables_per_word[]": (int, 1, None, False),
    "synth.speech.words_per_phrase[]": (int, 1, None, False),
    "synth.speech.word_gap_s[]": (float, 0, None, False),
    "synth.speech.pause_s[]": (float, 0, None, False),
    "synth.speech.stress_prob": (float, 0, 1, False),
    "synth.speech.consonant_prob": (float, 0, 1, False),
    "synth.speech.consonant_s[]": (float, 0, None, False),
    "synth.speech.consonant_band_hz[]": (float, 1, None, False),
    "synth.speech.consonant_level": (float, 0, None, False),
    "synth.speech.f0_hz[]": (float, 1, None, False),
    "synth.speech.tract_scale[]": (float, 1e-3, None, False),
    "synth.speech.f0_declination": (float, None, 0.99, False),   # 1: the pitch falls to 0 Hz at a phrase's end
    "synth.speech.f0_stress_rise": (float, -0.99, None, False),
    "synth.speech.f0_jitter": (float, 0, None, False),
    "synth.speech.breath": (float, 0, None, False),
    "synth.speech.stress_gain_db": (float, None, None, False),
    "synth.speech.level_sd_db": (float, 0, None, False),
    "synth.speech.attack_s": (float, 0, None, False),
    "synth.speech.release_s": (float, 0, None, False),
    "synth.speech.level_dbfs": (float, None, 0, False),
    "synth.speech.noise_floor_db": (float, None, 0, False),
    "synth.speech.formant_bandwidth_hz[]": (float, 1e-3, None, False),
    "synth.espeak.rate_wpm[]": (float, 1, None, False),
    "synth.espeak.pitch[]": (float, 0, 99, False),                   # espeak-ng's -p and -a scales: 0..99
    "synth.espeak.pitch_range[]": (float, 0, 99, False),
    "synth.espeak.word_gap_10ms[]": (int, 0, None, False),
    "synth.espeak.words_per_sentence[]": (int, 1, None, False),
    "synth.espeak.comma_prob": (float, 0, 1, False),
    "synth.espeak.lead_in_s[]": (float, 0, None, False),
    "synth.espeak.lead_out_s[]": (float, 0, None, False),
    "synth.espeak.pause_s[]": (float, 0, None, False),
    "synth.espeak.phrase_gap_s": (float, 0, None, False),
    "synth.espeak.level_dbfs": (float, None, 0, False),
    "synth.room.source_rates[]": (int, 1000, 768000, False),
    "synth.room.highpass_hz[]": (float, 1e-3, None, False),
    "synth.room.lowpass_hz[]": (float, 1e-3, None, False),
    "synth.room.reverb_prob": (float, 0, 1, False),
    "synth.room.rt60_s[]": (float, 1e-3, None, False),
    "synth.room.drr_db[]": (float, None, None, False),
    "synth.room.snr_db[]": (float, None, None, False),
    "synth.room.noise_alpha[]": (float, None, None, False),
    "synth.room.level_dbfs[]": (float, None, 0, False),
    "synth.motion.stroke_lag_s": (float, None, None, False),
    "synth.motion.stroke_min_gap": (float, 0, None, False),
    "synth.motion.loop_max_gap_s": (float, 0, None, False),
    "synth.motion.prep_scale": (float, 1e-3, None, False),
    "synth.motion.loop_max_scale": (float, 0, None, False),
    "synth.motion.loop_width": (float, 0, None, False),
    "synth.motion.hit_ramp_s": (float, 1e-3, None, False),
    "synth.motion.hit_pause_s": (float, 1e-3, None, False),
    "synth.motion.rest_pause": (float, 0, None, False),
    "synth.motion.other_hand": (float, 0, None, False),
    "synth.motion.knee_reach": (float, 1e-3, 1, False),
    "synth.motion.ankle_forward": (float, None, None, False),
    "synth.motion.toe_out": (float, None, None, False),
    "synth.motion.sway_fore_aft": (float, None, None, False),
    "synth.motion.spine_follow": (float, None, None, False),
    "synth.motion.chest_stroke": (float, None, None, False),
    "synth.motion.bob_stroke": (float, None, None, False),
    "synth.motion.pause_narrow_cm": (float, None, None, False),
    "synth.motion.wrist_stroke": (float, None, None, False),
    "synth.motion.idle_hand_cm": (float, 0, None, False),
    "synth.motion.idle_spine_deg": (float, 0, None, False),
    "synth.motion.idle_head_deg": (float, 0, None, False),
    "synth.motion.idle_finger_deg": (float, 0, None, False),
    "synth.motion.look_freq": (float, 0, None, False),
    "synth.motion.finger_spread[]": (float, None, None, False),
    "synth.motion.finger_joint_weights[]": (float, 0, None, False),
}
# [low, high] pairs that a value is drawn between
RANGES = ("data.replica.take_seconds", "synth.take_seconds", "synth.acoustic_onset.window_s",
          "synth.speech.lead_in_s", "synth.speech.lead_out_s",
          "synth.speech.syllable_s", "synth.speech.syllables_per_word", "synth.speech.words_per_phrase",
          "synth.speech.word_gap_s", "synth.speech.pause_s", "synth.speech.consonant_s",
          "synth.speech.consonant_band_hz", "synth.speech.f0_hz", "synth.speech.tract_scale", "synth.espeak.rate_wpm",
          "synth.espeak.pitch", "synth.espeak.pitch_range", "synth.espeak.word_gap_10ms",
          "synth.espeak.words_per_sentence", "synth.espeak.lead_in_s", "synth.espeak.lead_out_s",
          "synth.espeak.pause_s", "synth.room.highpass_hz", "synth.room.lowpass_hz", "synth.room.rt60_s",
          "synth.room.drr_db", "synth.room.snr_db", "synth.room.noise_alpha", "synth.room.level_dbfs")


# Style parameters (conf/synth `styles`) with bounds; the others are any finite number, `stroke_dir` three of them.
STYLE_NUMBERS: dict[str, Spec] = {"stroke_dur": (float, 1e-3, None, False), "stroke_prob": (float, 0, 1, False),
                                  "two_hand": (float, 0, 1, False), "sway_period": (float, 1e-3, None, False),
                                  "idle_freq": (float, 0, None, False)}
ANY_NUMBER: Spec = (float, None, None, False)


def check_synth_tables(synth: Mapping[str, Any]) -> None:
    """One-line UserError for the first bad entry of the synth tables that NUMBERS cannot name one by one: the
    vowels' formants, the consonant band against the sample rate, the per-take jitter and the styles."""
    speech, nyquist = synth.get("speech", {}), synth.get("sample_rate", 0) / 2
    band, widths, vowels = speech.get("consonant_band_hz"), speech.get("formant_bandwidth_hz"), speech.get("vowels")
    if isinstance(band, (list, tuple)) and len(band) == 2 and not band[0] < band[1] < nyquist:
        raise UserError(f"synth.speech.consonant_band_hz must be [low, high] with low < high < synth.sample_rate / 2 "
                        f"({nyquist:g}), got {list(band)}")
    if vowels is not None:
        if not isinstance(vowels, (list, tuple)) or not vowels:
            raise UserError(f"synth.speech.vowels must be a non-empty list of formant lists, got {vowels!r}")
        n = len(widths) if isinstance(widths, (list, tuple)) else None
        for i, vowel in enumerate(vowels):
            if not isinstance(vowel, (list, tuple)) or (n is not None and len(vowel) != n):
                raise UserError(f"synth.speech.vowels[{i}] must list one formant per formant_bandwidth_hz entry "
                                f"({n if n is not None else '?'}), got {vowel!r}")
            raise_first(number_problem(f"synth.speech.vowels[{i}][{j}]", f, (float, 1, nyquist, False))
                        for j, f in enumerate(vowel))
    jitter = synth.get("jitter", {})
    raise_first(number_problem(f"synth.jitter.{key}", value, (float, 0, None, False))
                for key, value in (jitter.items() if isinstance(jitter, Mapping) else ()))
    styles = synth.get("styles", {})
    for style, table in (styles.items() if isinstance(styles, Mapping) else ()):
        if not isinstance(table, Mapping):
            raise UserError(f"synth.styles.{style} must be a mapping of style parameters, got {table!r}")
        for key, value in table.items():
            name = f"synth.styles.{style}.{key}"
            if key == "stroke_dir":
                if not isinstance(value, (list, tuple)) or len(value) != 3:
                    raise UserError(f"{name} must be three numbers (a direction), got {value!r}")
                raise_first(number_problem(f"{name}[{i}]", v, ANY_NUMBER) for i, v in enumerate(value))
            else:
                raise_first([number_problem(name, value, STYLE_NUMBERS.get(key, ANY_NUMBER))])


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
        raise_first(problems)
    if _under("synth.speech", selected) and isinstance(values.get("synth"), Mapping):
        check_synth_tables(values["synth"])
    if _under("audio.fmax", selected) and "audio" in values:
        audio = values["audio"]
        if audio["fmin"] >= audio["fmax"]:
            raise UserError(f"audio.fmin ({audio['fmin']}) must be below audio.fmax ({audio['fmax']})")
        if audio["fmax"] > audio["sample_rate"] / 2:
            raise UserError(f"audio.fmax ({audio['fmax']}) must be at most half audio.sample_rate "
                            f"({audio['sample_rate']})")
        if audio["hop_length"] > audio["n_fft"]:
            raise UserError(f"audio.hop_length ({audio['hop_length']}) must be at most audio.n_fft ({audio['n_fft']})")
