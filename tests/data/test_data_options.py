"""The data stages' numeric checks (pipeline.data.options, run by `stage_config`): every shipped preset passes,
every table key exists, and a wrong kind, an out-of-range value or an inconsistent audio setting is one line
naming the key, from the real stages, with nothing written."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.config_numbers import MISSING, lookup
from pipeline.data.options import NUMBERS, RANGES, check_data_numbers
from pipeline.errors import UserError

ROOT = Path(__file__).resolve().parents[2]
GROUPS = ["seed", "data", "audio", "features", "synth"]


def _values(*overrides: str) -> dict:
    return OmegaConf.to_container(compose(list(overrides)), resolve=True)


@pytest.mark.parametrize("overrides", [[], ["data=zeggs"], ["data=zeggs_clean"], ["synth=full"],
                                       ["experiment=paper"], ["experiment=paper_smoke"], ["experiment=cpu_full"]])
def test_every_shipped_preset_passes(overrides) -> None:
    check_data_numbers(_values(*overrides), GROUPS)


def test_every_table_key_exists() -> None:
    default, zeggs = _values(), _values("data=zeggs")
    for key in NUMBERS:
        node = lookup(zeggs if key.startswith("data.replica.") else default, key.removesuffix("[]"))
        assert node is not MISSING, key
        assert isinstance(node, list) == key.endswith("[]"), key
    assert all(f"{r}[]" in NUMBERS for r in RANGES)


@pytest.mark.parametrize("override,line", [
    ("audio.sample_rate=abc", "audio.sample_rate must be an integer in 1000..768000, got 'abc'"),
    ("audio.hop_length=0", "audio.hop_length must be an integer >= 1, got 0"),
    ("audio.n_fft=512.5", "audio.n_fft must be an integer >= 2, got 512.5"),
    ("audio.fmin=8000", "audio.fmin (8000) must be below audio.fmax (7600.0)"),
    ("audio.fmax=9000", "audio.fmax (9000) must be at most half audio.sample_rate (16000)"),
    ("audio.hop_length=1000", "audio.hop_length (1000) must be at most audio.n_fft (800)"),
    ("features.speed_ratios=[0.9,x]", "features.speed_ratios[1] must be a finite number >= 0.001, got 'x'"),
    ("features.speed_ratios=2", "features.speed_ratios must be a list of numbers, got 2"),
    ("features.stats_trim=-2", "features.stats_trim must be an integer >= 0, got -2"),
    ("data.fps=0", "data.fps must be a finite number >= 0.001, got 0"),
    ("seed=1.5", "seed must be an integer in 0..4294967295, got 1.5"),
    ("synth.take_seconds=[abc,3]", "synth.take_seconds[0] must be a finite number >= 0.001, got 'abc'"),
    ("synth.take_seconds=[9,3]", "synth.take_seconds must be a range [low, high] with low <= high, got [9, 3]"),
    ("synth.take_seconds=[5]", "synth.take_seconds must be a range [low, high] with low <= high, got [5]"),
    ("data.replica.take_seconds=[5,3]",
     "data.replica.take_seconds must be a range [low, high] with low <= high, got [5, 3]"),
    # the synthetic voice's and motion's own knobs (each was a traceback in a worker, or a phrase that never ends)
    ("synth.speech.syllable_s=[0.3,-1]", "synth.speech.syllable_s[1] must be a finite number >= 0.001, got -1"),
    ("synth.speech.stress_prob=abc", "synth.speech.stress_prob must be a finite number in 0..1, got 'abc'"),
    ("synth.speech.words_per_phrase=[0,0]", "synth.speech.words_per_phrase[0] must be an integer >= 1, got 0"),
    ("synth.speech.pause_s=[1,0.5]", "synth.speech.pause_s must be a range [low, high] with low <= high, got [1, 0.5]"),
    ("synth.speech.consonant_band_hz=[2500,30000]", "synth.speech.consonant_band_hz must be [low, high] with "
     "low < high < synth.sample_rate / 2 (24000), got [2500, 30000]"),
    ("synth.speech.vowels=[[700,1000]]", "synth.speech.vowels[0] must list one formant per formant_bandwidth_hz "
     "entry (3), got [700, 1000]"),
    ("synth.speech.vowels=[[700,1000,0]]", "synth.speech.vowels[0][2] must be a finite number in 1..24000.0, got 0"),
    ("synth.espeak.pitch=[25,120]", "synth.espeak.pitch[1] must be a finite number in 0..99, got 120"),
    ("synth.room.reverb_prob=1.5", "synth.room.reverb_prob must be a finite number in 0..1, got 1.5"),
    ("synth.motion.knee_reach=1.2", "synth.motion.knee_reach must be a finite number in 0.001..1, got 1.2"),
    ("synth.jitter.lean=-1", "synth.jitter.lean must be a finite number >= 0, got -1"),
    ("synth.styles.Angry.stroke_prob=2", "synth.styles.Angry.stroke_prob must be a finite number in 0..1, got 2"),
    ("synth.styles.Happy.stroke_dir=[1,2]", "synth.styles.Happy.stroke_dir must be three numbers (a direction), "
     "got [1, 2]"),
    ("synth.styles.Sad.lean=x", "synth.styles.Sad.lean must be a finite number, got 'x'"),
])
def test_a_bad_number_is_one_line_naming_the_key(override, line) -> None:
    with pytest.raises(UserError) as err:
        check_data_numbers(_values(override, *(["data=zeggs"] if override.startswith("data.replica") else [])),
                           GROUPS)
    assert str(err.value) == line


def test_only_the_keys_a_stage_reads_are_checked() -> None:
    values = _values("audio.sample_rate=abc")
    check_data_numbers(values, ["data.fps", "features", "synth"])  # no audio key among them
    with pytest.raises(UserError):
        check_data_numbers(values, ["audio.sample_rate"])


def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=120)


@pytest.mark.parametrize("module,args,line", [
    ("pipeline.stages.features", ["audio.sample_rate=abc"],
     "error: audio.sample_rate must be an integer in 1000..768000, got 'abc'"),
    ("pipeline.stages.synthesize", ["synth.take_seconds=[9,3]"],
     "error: synth.take_seconds must be a range [low, high] with low <= high, got [9, 3]"),
    ("pipeline.stages.synthesize", ["synth.speech.words_per_phrase=[0,0]"],
     "error: synth.speech.words_per_phrase[0] must be an integer >= 1, got 0"),
    # the replica command (not a stage): the flag before an override, a bad replica length and a bad voice knob
    ("pipeline.data.replica", ["{tmp}/replica", "--unzipped", "data.replica.take_seconds=[5,3]"],
     "error: data.replica.take_seconds must be a range [low, high] with low <= high, got [5, 3]"),
    ("pipeline.data.replica", ["{tmp}/replica", "synth.speech.stress_prob=abc"],
     "error: synth.speech.stress_prob must be a finite number in 0..1, got 'abc'"),
])
def test_the_real_stage_refuses_before_reading_or_writing_anything(tmp_path, module, args, line) -> None:
    out = [f"paths.processed={tmp_path / 'processed'}", f"paths.synthetic={tmp_path / 'synthetic'}"]
    proc = _run(module, *(a.format(tmp=tmp_path) for a in args), *out)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [line], proc.stderr
    assert not any(tmp_path.iterdir())
