"""The readers of user input under fuzz, their valid seed files and what a valid result must satisfy.

Each target reads a (mutated) file the way the pipeline does. The contract (docs/ARCHITECTURE.md,
"Errors and faults"): the reader returns a valid object or raises `UserError` naming the file; any other exception,
an error that does not name the file, an invalid result or a read slower than the bound is a finding.
The authors' release folder is fuzzed as a zip of a whole tiny release (pipeline/fuzz/release.py); the
real-data ingest's archive and info.csv in pipeline/fuzz/corpus.py.
"""
from __future__ import annotations

import functools
import io
import signal
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pipeline.errors import UserError
from pipeline.fuzz import corpus as corpus_fuzz
from pipeline.fuzz import mutate as mut
from pipeline.fuzz import release as release_fuzz


class Finding(Exception):
    """A reader broke its contract on one input: crashed, hung, misnamed the file or returned garbage."""


class _Hang(BaseException):
    """Raised by the alarm when a read exceeds its time bound (BaseException: readers may catch Exception)."""


@dataclass(frozen=True)
class Target:
    """One reader under fuzz."""

    name: str
    suffix: str                                   # file name suffix of its inputs
    seeds: Callable[[], tuple[bytes, ...]]        # valid files to mutate
    read: Callable[[Path], None]                  # read + validate; raises Finding on a broken contract
    mutations: tuple[mut.Mutation, ...]
    max_steps: int = 3
    names_file: bool = True                       # the UserError must name the file


def _on_alarm(signum, frame):  # noqa: ARG001
    raise _Hang()


def run_case(target: Target, path: Path, time_bound_s: float) -> None:
    """Read `path` with `target`; raise Finding when the contract is broken (within `time_bound_s`)."""
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, time_bound_s)
    try:
        target.read(path)
    except UserError as err:
        if "\n" in str(err):
            raise Finding(f"{target.name}: error message spans several lines: {str(err)!r}") from None
        if target.names_file and str(path) not in str(err):
            raise Finding(f"{target.name}: error does not name the file: {err}") from None
    except Finding:
        raise
    except _Hang:
        raise Finding(f"{target.name}: no answer within {time_bound_s:g} s") from None
    except Exception as err:  # noqa: BLE001 -- the point: anything else is a finding
        tb = traceback.format_exception(type(err), err, err.__traceback__)
        raise Finding(f"{target.name}: {type(err).__name__}: {err}\n{''.join(tb[-6:])}") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def warm(target: Target) -> None:
    """Read every seed once, untimed: first imports (librosa's numba kernels take many seconds on a loaded
    machine) must not count against the time bound, nor be interrupted half-way by its alarm."""
    import tempfile

    if target.name.startswith("audio_"):
        import librosa  # noqa: F401 -- the fallback reader's import, otherwise first met under the alarm

    with tempfile.TemporaryDirectory() as tmp:
        for raw in target.seeds():
            path = Path(tmp) / f"seed{target.suffix}"
            path.write_bytes(raw)
            target.read(path)


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise Finding(f"invalid result: {what}")


# ------------------------------------------------------------------------------------------------ BVH


@functools.cache
def _bvh_seeds() -> tuple[bytes, ...]:
    import tempfile

    from pipeline.motion import bvh as bvh_mod
    from pipeline.motion.bvh_bench import synthetic_bvh

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for joints, frames, fps in ((4, 5, 60.0), (6, 3, 120.0)):
            path = Path(tmp) / "seed.bvh"
            bvh_mod.write_bvh(path, synthetic_bvh(joints, frames, seed=joints, fps=fps), precision=4)
            out.append(path.read_bytes())
    return tuple(out)


def check_bvh(bvh) -> None:
    """The invariants of a BVH as read: layout consistent, values finite, a positive finite frame time."""
    J = len(bvh.names)
    _require(J >= 1 and bvh.parents.shape == (J,) and bvh.offsets.shape == (J, 3), "joint arrays disagree")
    _require(bvh.parents[0] == -1 and bool((bvh.parents[1:] < np.arange(1, J)).all())
             and bool((bvh.parents[1:] >= 0).all()), "parents not in file order")
    _require(bvh.motion.shape == (bvh.n_frames, sum(len(c) for c in bvh.channels)), "motion shape")
    _require(bool(np.isfinite(bvh.motion).all() and np.isfinite(bvh.offsets).all()), "non-finite values")
    _require(bool(np.isfinite(bvh.frame_time) and bvh.frame_time > 0 and np.isfinite(bvh.fps)), "frame time")


def read_bvh_case(path: Path) -> None:
    """The BVH tool's path: read, check, convert to local rotations and resample to 60 fps."""
    from pipeline.motion import bvh as bvh_mod
    from pipeline.motion.resample import resample

    bvh = bvh_mod.read_bvh(path)
    check_bvh(bvh)
    quats, positions = bvh_mod.bvh_to_local(bvh)
    _require(bool(np.isfinite(quats).all() and np.isfinite(positions).all()), "non-finite local pose")
    out = resample(bvh, 60.0)
    check_bvh(out)


# ------------------------------------------------------------------------------------- style example

STYLE_NAMES = ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftArm", "LeftHand", "RightArm",
               "RightHand")
STYLE_PARENTS = (-1, 0, 1, 2, 3, 4, 3, 6, 3, 8)
STYLE_OFFSETS = ((0, 100, 0), (0, 10, 0), (0, 10, 0), (0, 10, 0), (0, 15, 0), (0, 10, 2), (15, 5, 0),
                 (25, 0, 0), (-15, 5, 0), (-25, 0, 0))
# the feature options of conf/features/default.yaml that a style example needs
STYLE_FEATURES = {"spine_joint": "Spine2", "head_joint": "Head", "gaze_distance": 100.0}
STYLE_FPS = 60.0
STYLE_MIN_FRAMES = 4


@functools.cache
def _style_seeds() -> tuple[bytes, ...]:
    import tempfile

    from pipeline.motion import bvh as bvh_mod
    from pipeline.motion import rotations as R

    rng = np.random.default_rng(0)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for frames, fps in ((8, 60.0), (6, 30.0)):
            euler = rng.uniform(-40, 40, (frames, len(STYLE_NAMES), 3))
            pos = np.broadcast_to(np.array(STYLE_OFFSETS, float), (frames, len(STYLE_NAMES), 3)).copy()
            pos[:, 0] += rng.normal(0, 2, (frames, 3))
            b = bvh_mod.local_to_bvh(list(STYLE_NAMES), np.array(STYLE_PARENTS), np.array(STYLE_OFFSETS, float),
                                     R.quat_from_euler(euler, "ZYX"), pos, 1.0 / fps)
            path = Path(tmp) / "style.bvh"
            bvh_mod.write_bvh(path, b, precision=3)
            out.append(path.read_bytes())
    return tuple(out)


def read_style_case(path: Path) -> None:
    """generate's style-example path: read on the model's skeleton, resample, extract pose features."""
    from pipeline.generation.style import load_example
    from pipeline.motion.skeleton import Skeleton

    sk = Skeleton(list(STYLE_NAMES), np.array(STYLE_PARENTS), np.array(STYLE_OFFSETS, dtype=float))
    ex = load_example(path, sk, STYLE_FEATURES, STYLE_FPS, STYLE_MIN_FRAMES)
    _require(ex.anim.ndim == 2 and ex.anim.shape[0] >= STYLE_MIN_FRAMES, f"features shape {ex.anim.shape}")
    _require(bool(np.isfinite(ex.anim).all()), "non-finite style features")


# ---------------------------------------------------------------------------------------------- audio

AUDIO_RATE = 16000  # conf/audio/default.yaml's sample_rate


def _audio_seeds(fmt: str, subtypes: tuple[str, ...]) -> Callable[[], tuple[bytes, ...]]:
    @functools.cache
    def seeds() -> tuple[bytes, ...]:
        import soundfile as sf

        rng = np.random.default_rng(1)
        out = []
        for k, subtype in enumerate(subtypes):
            rate = (16000, 22050, 8000)[k % 3]
            x = 0.3 * rng.standard_normal((rate // 20, 1 + k % 2)).astype(np.float32)
            buf = io.BytesIO()
            sf.write(buf, x, rate, format=fmt, subtype=subtype)
            out.append(buf.getvalue())
        return tuple(out)

    return seeds


def read_audio_case(path: Path) -> None:
    """The loader every stage uses: any container, any rate, as mono float32 at the model's rate."""
    from pipeline.audio import load_audio

    x = load_audio(path, AUDIO_RATE)
    _require(x.ndim == 1 and x.size > 0 and x.dtype == np.float32, f"audio {x.dtype} {x.shape}")
    _require(bool(np.isfinite(x).all()), "non-finite samples")


# -------------------------------------------------------------------------------------------- ratings


@functools.cache
def _ratings_seeds() -> tuple[bytes, ...]:
    rng = np.random.default_rng(2)
    rows = ["study,dataset,participant,page,system,style,rating"]
    for p in range(4):
        for page in (1, 2):
            for s, sys in enumerate(("GT", "MM", "MG")):
                rows.append(f"naturalness,ours,P{p},{page},{sys},,{int(rng.integers(0, 101)) if s else 70 + p}")
    two = ["study,dataset,participant,page,system,style,rating"]
    for p in range(3):
        for page, sty in ((1, "Happy"), (2, "Sad")):
            for sys in ("GT", "ZEGGS"):
                two.append(f"style,TSG,P{p},{page},{sys},{sty},{rng.normal(50, 20):.2f}")
    return ("\n".join(rows).encode() + b"\n", "\r\n".join(two).encode() + b"\r\n")


def read_ratings_case(path: Path) -> None:
    """`python -m pipeline.commands.analysis`: load and validate the runs, then the whole analysis."""
    from analysis.ratings import load_runs
    from analysis.report import analyse

    options = _analysis_options()
    runs = load_runs(path, options)
    for run in runs:
        _require(run.cells.shape == (len(run.participants), len(run.systems), len(run.styles)), "cells shape")
        _require(bool(np.isfinite(run.cells).all()), "non-finite cell means")
    res = analyse(runs, options)
    _require(len(res.descriptives) > 0, "no descriptives")


# ----------------------------------------------------------------------------------------- checkpoint

CKPT_MODEL = {"speech": {"hidden_dim": 8, "output_dim": 8, "kernel_size": 3, "dropout": 0.1},
              "style": {"hidden_dim": 8, "embedding_dim": 4, "heads": 2, "conv_dropout": 0.1, "attn_dropout": 0.1,
                        "kernel_size": 3},
              "generator": {"hidden_dim": 8, "layers": 1, "init_hidden_dim": 8}}


@functools.cache
def _settings() -> dict:
    from omegaconf import OmegaConf

    from pipeline.config import compose

    root = compose()
    return {"audio": OmegaConf.to_container(root.audio), "features": OmegaConf.to_container(root.features)}


@functools.cache
def _analysis_options():
    from analysis.options import options_from_mapping
    from pipeline.config import compose

    return options_from_mapping(compose().stats.analysis)


@functools.cache
def _checkpoint_seeds() -> tuple[bytes, ...]:
    import torch

    from pipeline.model.zeggs import build_model

    torch.manual_seed(0)
    J = len(STYLE_NAMES)
    model = build_model(CKPT_MODEL, n_joints=J, audio_dim=81, dt=1.0 / 60.0)
    skeleton = {"names": list(STYLE_NAMES), "parents": list(STYLE_PARENTS),
                "offsets": [list(map(float, o)) for o in STYLE_OFFSETS]}
    buf = io.BytesIO()
    settings = _settings()  # the audio and feature settings training stores with a model
    torch.save({"model": model.state_dict(), "skeleton": skeleton, "iteration": 0,
                "model_cfg": {**CKPT_MODEL, "n_joints": J, "audio_dim": 81, "dt": 1.0 / 60.0}, **settings}, buf)
    return (buf.getvalue(),)


_LEAF_VALUES = (None, 0, -1, 10**12, float("nan"), float("inf"), 1e-30, "x", [], {}, True)


def mutate_checkpoint_structure(raw: bytes, c: mut.Chooser) -> bytes:
    """Rewrite one value of the checkpoint's dict tree (config numbers, skeleton, tensors) and save it again."""
    import torch

    try:
        ckpt = torch.load(io.BytesIO(raw), weights_only=True)
    except Exception:  # noqa: BLE001 -- an earlier byte mutation broke it: nothing structured to mutate
        return raw
    slots: list[tuple[object, object]] = []

    def walk(node: object) -> None:
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            slots.append((node, key))
            walk(value)

    walk(ckpt)
    if not slots:
        return raw
    node, key = slots[c.int(0, len(slots) - 1)]
    value = node[key]  # type: ignore[index]
    choice = c.int(0, len(_LEAF_VALUES) + 2)
    if choice == len(_LEAF_VALUES) and isinstance(value, torch.Tensor) and value.numel():
        value = value.clone().flatten()[: c.int(0, value.numel() - 1)]  # wrong shape
    elif choice == len(_LEAF_VALUES) + 1 and isinstance(value, torch.Tensor) and value.is_floating_point():
        value = torch.full_like(value, float("nan"))
    else:
        value = _LEAF_VALUES[min(choice, len(_LEAF_VALUES) - 1)]
    if choice == len(_LEAF_VALUES) + 2 and isinstance(node, dict):
        del node[key]  # a missing entry
    else:
        node[key] = value  # type: ignore[index]
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    return buf.getvalue()


def read_checkpoint_case(path: Path) -> None:
    """generate's checkpoint loader (weights_only): a usable model on a valid skeleton, or a UserError."""
    import torch

    from pipeline.generation.checkpoint import load_checkpoint

    loaded = load_checkpoint(path)
    sk = loaded.skeleton
    _require(sk.parents.shape == (sk.num_joints,) and sk.offsets.shape == (sk.num_joints, 3), "skeleton arrays")
    _require(bool(np.isfinite(sk.offsets).all()), "non-finite skeleton offsets")
    _require(all(torch.isfinite(p).all() for p in loaded.model.parameters()), "non-finite weights")


# ---------------------------------------------------------------------------------------- overrides


@functools.cache
def _override_seeds() -> tuple[bytes, ...]:
    return (b"seed=3\ntemperature=0.5\nspeech=a.wav\n", b"train.iters=5\nmodel.speech.hidden_dim=8\nseed=1\n",
            b"style=[a.bvh,b.bvh]\nweights=[0.5,0.5]\nfeatures.mirror=false\n")


@functools.cache
def _hydra_seeds() -> tuple[bytes, ...]:
    return (b"model=zeggs\ntrain.iters=5\n", b"experiment=paper\nseed=3\n", b"data=zeggs\naudio.sample_rate=8000\n")


def read_overrides_case(path: Path) -> None:
    """Stage CLI arguments (one per line): params.yaml overrides, and the generate command's options."""
    from omegaconf import DictConfig

    from pipeline.config import full_config
    from pipeline.generation.generator import generate_options

    args = path.read_bytes().decode("utf-8", errors="surrogateescape").splitlines()
    options = set(generate_options())  # the generate command's keys; the rest are a stage's params.yaml keys
    mine = [a for a in args if a.lstrip("+~").split("=", 1)[0].split(".")[0] in options]
    _require(isinstance(full_config([a for a in args if a not in mine]), DictConfig), "not a config")
    _require(isinstance(generate_options(mine), DictConfig), "not generation options")


def read_hydra_case(path: Path) -> None:
    """Hydra overrides (one per line) of the stand-alone tools (`python -m pipeline.commands.generate`, `summary`)."""
    from omegaconf import DictConfig

    from pipeline.config import compose

    args = path.read_bytes().decode("utf-8", errors="surrogateescape").splitlines()
    _require(isinstance(compose(args), DictConfig), "not a config")


@functools.cache
def _batch_seeds() -> tuple[bytes, ...]:
    head = b"base_path,audio,style,file_name,temperature,seed,use_gpu,frames,first_pose,generate\n"
    return (head + b"data,talk.wav,happy.bvh,Happy,1,1234,TRUE,,happy.bvh,TRUE\n"
            b"data,talk.wav,sad.bvh;happy.bvh,Mix,0.5,7,FALSE,10 170,mean,TRUE\n",
            head + b"..\\data\\clean,005_Neutral_4_x_1_0.wav,005_Neutral_4_x_1_0.bvh,Neutral,1,1234,TRUE,,"
            b"005_Neutral_4_x_1_0.bvh,TRUE\n")


def read_batch_case(path: Path) -> None:
    """`python -m pipeline.commands.generate batch=jobs.csv`: every row parsed, its paths inside their folders."""
    from pipeline.generation.batch import parse_jobs

    for job in parse_jobs(path):
        _require(bool(job.out_name) and "/" not in job.out_name and job.out_name.endswith(".bvh"), "output name")


# ---------------------------------------------------------------------------------------------- table

AUDIO_FORMATS = {"wav": ("WAV", ("PCM_16", "FLOAT", "PCM_24")), "flac": ("FLAC", ("PCM_16", "PCM_24")),
                 "ogg": ("OGG", ("VORBIS",)), "aiff": ("AIFF", ("PCM_16", "FLOAT")),
                 "mp3": ("MP3", ("MPEG_LAYER_III",))}

TARGETS: dict[str, Target] = {
    "bvh": Target("bvh", ".bvh", _bvh_seeds, read_bvh_case, mut.TEXT),
    "style_bvh": Target("style_bvh", ".bvh", _style_seeds, read_style_case, mut.TEXT),
    **{f"audio_{ext}": Target(f"audio_{ext}", f".{ext}", _audio_seeds(fmt, subtypes), read_audio_case, mut.BINARY)
       for ext, (fmt, subtypes) in AUDIO_FORMATS.items()},
    "ratings_csv": Target("ratings_csv", ".csv", _ratings_seeds, read_ratings_case, mut.TEXT),
    "batch_csv": Target("batch_csv", ".csv", _batch_seeds, read_batch_case, mut.TEXT),
    "checkpoint": Target("checkpoint", ".pt", _checkpoint_seeds, read_checkpoint_case,
                         mut.BINARY + (mutate_checkpoint_structure,) * 6, max_steps=2),
    "overrides": Target("overrides", ".args", _override_seeds, read_overrides_case, mut.TEXT, names_file=False),
    "hydra_overrides": Target("hydra_overrides", ".args", _hydra_seeds, read_hydra_case, mut.TEXT,
                              names_file=False),
    # info.csv's errors may name a take's file in the corpus folder instead: read_info_case checks that itself
    "info_csv": Target("info_csv", ".csv", corpus_fuzz.info_seeds, corpus_fuzz.read_info_case, mut.TEXT,
                       names_file=False),
    "archive": Target("archive", ".zip", corpus_fuzz.archive_seeds, corpus_fuzz.read_archive_case, mut.BINARY),
    # the error names a file inside the unpacked release, which read_release_case checks itself
    "release": Target("release", ".zip", release_fuzz.seeds, release_fuzz.read_release_case,
                      (release_fuzz.mutate_member,), max_steps=2, names_file=False),
}


def make_input(target: Target, c: mut.Chooser) -> bytes:
    """One mutated input: a seed file of the target with 1..max_steps of its mutations applied."""
    seeds = target.seeds()
    return mut.mutate(seeds[c.int(0, len(seeds) - 1)], c, target.mutations, target.max_steps)
