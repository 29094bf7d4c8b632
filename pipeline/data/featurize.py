"""The `features` stage: mirror and speed-augment every take, extract pose and speech features, and
compute normalisation statistics on the training split (docs/features.md).

Outputs (compact .npy arrays and CSV/JSON, no pickles) in `<paths.processed>/features/`:
anim.npy (N, 1134) float32, audio.npy (N, 81) float32, root_pos.npy (N, 3), root_rot.npy (N, 4),
clips.csv (one row per clip with its frame range), skeleton.json and stats.npz.
"""
from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline import audio as audio_mod
from pipeline.errors import UserError
from pipeline.io import WRITE_ERRNOS, atomic_dir
from pipeline.scratch import scratch_dir
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.resample import resample
from pipeline.motion.features import BLOCKS, block_slices, extract, output_dim
from pipeline.motion.mirror import mirror
from pipeline.workers import results_in_order, worker_count

log = logging.getLogger(__name__)

CLIP_COLUMNS = ["clip", "take", "style", "mirror", "speed", "start", "stop", "split"]


@dataclass
class Clip:
    """Features of one (take, mirror, speed) variant."""

    meta: dict[str, Any]
    anim: np.ndarray | Rows  # Rows: spilled to a file by a worker (`_worker`)
    audio: np.ndarray | Rows
    root_pos: np.ndarray
    root_rot: np.ndarray
    stats: tuple["Moments", "Moments"] | None = None  # moments of a training clip's pose and speech frames


def _base_name(take: str) -> str:
    """Strip the `_x_1_0` length-ratio suffix of a ZEGGS take name."""
    return re.sub(r"_x_\d+_\d+$", "", take)


def clip_name(take: str, mirrored: bool, speed: float) -> str:
    """Clip name in the authors' convention: `NNN_Style_K[_mirror]_x_1_0`."""
    ratio = f"{speed:.1f}".replace(".", "_")
    return f"{_base_name(take)}{'_mirror' if mirrored else ''}_x_{ratio}"


def _release_mirror(row: Mapping[str, Any]) -> str | None:
    """The release's mirrored BVH of a manifest row (ingest's `mirror` = `release`), or None to self-mirror."""
    if row.get("mirror") == "release" and isinstance(row.get("mirror_bvh"), str) and row["mirror_bvh"]:
        return row["mirror_bvh"]
    return None


def take_clips(row: Mapping[str, Any], cfg: Mapping[str, Any]) -> list[Clip]:
    """All feature clips of one take: speed ratios x (original, mirrored).

    The mirrored copy is the release's own mirror take where ingest found one, else this take mirrored
    here; either way each BVH's own bone offsets go into its features.
    """
    fps = float(cfg["data"]["fps"])
    acfg = cfg["audio"]
    fcfg = cfg["features"]
    sr = int(acfg["sample_rate"])
    wave = audio_mod.load_audio(row["wav"], sr)
    ratios = [1.0] + [float(r) for r in fcfg["speed_ratios"] if float(r) != 1.0]
    release_mirror = _release_mirror(row)
    sources = [(bvh_mod.read_bvh(row["bvh"]), False)]
    if fcfg["mirror"] and release_mirror is not None:
        sources.append((bvh_mod.read_bvh(release_mirror), True))
    out: list[Clip] = []
    for ratio in ratios:
        if ratio == 1.0:
            w = wave
        else:
            import librosa

            w = librosa.resample(wave, orig_sr=sr, target_sr=int(round(sr * ratio)), res_type="soxr_hq")
        for bvh, is_mirror_take in sources:
            if ratio == 1.0:
                b = bvh
            else:
                # A copy `ratio` times as long: motion resampled to fps * ratio and played back at fps,
                # audio resampled the same way (pitch shifts with it, as in the authors' augmentation).
                b = resample(bvh, fps * ratio)
                b.frame_time = 1.0 / fps
            quats, positions = bvh_mod.bvh_to_local(b)
            speech = audio_mod.speech_features(w, sr, acfg, n_frames=quats.shape[0], fps=fps)
            if is_mirror_take:
                variants = [(True, quats, positions)]
            else:
                variants = [(False, quats, positions)]
                if fcfg["mirror"] and release_mirror is None:
                    variants.append((True, *mirror(quats, positions, b.names)))
            for mirrored, q, p in variants:
                f = extract(q, p, b.parents, b.names, 1.0 / fps, spine_joint=fcfg["spine_joint"],
                            head_joint=fcfg["head_joint"], gaze_distance=float(fcfg["gaze_distance"]))
                meta = {"clip": clip_name(row["take"], mirrored, ratio), "take": row["take"], "style": row["style"],
                        "mirror": mirrored, "speed": ratio, "split": row["split"]}
                out.append(Clip(meta, f.anim.astype(np.float32), speech, f.root_pos.astype(np.float32),
                                f.root_rot.astype(np.float32)))
    return out


@dataclass(frozen=True)
class Rows:
    """Rows that a worker wrote to a raw file (C order, no header), handed to the main process by name."""

    path: Path
    dtype: str
    shape: tuple[int, ...]

    def __len__(self) -> int:
        return self.shape[0]


def _spill(x: np.ndarray, path: Path) -> Rows:
    """Write `x` to the raw file `path`; its Rows."""
    try:
        with open(path, "wb") as f:  # not ndarray.tofile: its short write is an OSError without the errno
            f.write(np.ascontiguousarray(x).reshape(-1).view(np.uint8))
    except OSError as err:
        if err.errno not in WRITE_ERRNOS:
            raise
        path.unlink(missing_ok=True)
        raise UserError(f"cannot write a worker's rows here ({err.strerror}); paths.scratch: null keeps them in "
                        "the output's temporary folder", path.parent) from None
    return Rows(path, x.dtype.str, x.shape)


def _worker(args: tuple[dict[str, Any], dict[str, Any], Path | None]) -> list[Clip]:
    """A take's clips, with the moments of each training clip (less `stats_trim` frames at each end).

    The moments are taken here, in parallel, and only combined at the end: the statistics need no second
    pass over the whole corpus in the main process. With a `spill` folder the pose and speech rows go to
    files there (`paths.scratch`) and the clips carry their names: a worker's rows reach the output file by a
    copy inside the kernel instead of being pickled, piped and unpickled (18 s of the main process's CPU on
    the full corpus).
    """
    row, cfg, spill = args
    trim = int(cfg["features"]["stats_trim"])
    clips = take_clips(row, cfg)
    for k, c in enumerate(clips):
        if c.meta["split"] == "train":
            keep = slice(trim, max(trim, len(c.anim) - trim))
            c.stats = (moments(c.anim[keep]), moments(c.audio[keep]))
        if spill is not None:
            c.anim = _spill(c.anim, spill / f"{row['take']}.{k}.anim")
            c.audio = _spill(c.audio, spill / f"{row['take']}.{k}.audio")
    return clips


def frame_mask(clips: pd.DataFrame, total: int, trim: int, keep: np.ndarray) -> np.ndarray:
    """Boolean mask of frames in the kept clips, skipping `trim` frames at each end of every clip."""
    mask = np.zeros(total, dtype=bool)
    for start, stop in clips.loc[keep, ["start", "stop"]].itertuples(index=False):
        mask[start + trim: stop - trim] = True
    return mask


AUDIO_STD_MODES = ("pooled", "per_dim")


@dataclass(frozen=True)
class Moments:
    """Count, per-dimension mean and sum of squared deviations of a set of frames (float64)."""

    n: int
    mean: np.ndarray
    m2: np.ndarray


def moments(x: np.ndarray, chunk: int = 65536) -> Moments:
    """Moments of the rows of `x`, two passes in float64 chunks of at most `chunk` rows.

    Chunking keeps memory at one chunk instead of a float64 copy of the corpus (9 GB for the full one).
    """
    n = len(x)
    mean = np.zeros(x.shape[1])
    for i in range(0, n, chunk):
        mean += x[i:i + chunk].sum(axis=0, dtype=np.float64)
    mean /= max(n, 1)
    m2 = np.zeros(x.shape[1])
    for i in range(0, n, chunk):
        m2 += np.square(x[i:i + chunk] - mean).sum(axis=0)
    return Moments(n, mean, m2)


def combine_moments(parts: list[Moments], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and mean squared deviation of the union of `parts` (Chan et al.'s pairwise update)."""
    parts = [m for m in parts if m.n > 0]
    if not parts:
        return np.zeros(dim), np.zeros(dim)
    counts = np.array([m.n for m in parts], dtype=np.float64)
    means = np.stack([m.mean for m in parts])
    total = counts.sum()
    mean = counts @ means / total
    m2 = np.sum([m.m2 for m in parts], axis=0) + counts @ np.square(means - mean)
    return mean, m2 / total


def mask_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The [start, stop) runs of True in a boolean frame mask."""
    edges = np.flatnonzero(np.diff(mask.astype(np.int8), prepend=0, append=0))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _pooled_std(mean: np.ndarray, msd: np.ndarray) -> float:
    """Std over all values of a group of dimensions, about the group's overall mean (law of total variance)."""
    return float(np.sqrt(np.mean(msd) + np.var(mean)))


def _min_free_mb(value: Any) -> float:
    """paths.scratch_min_free_mb as a float; UserError unless it is a number of MB, at least 0."""
    try:
        mb = float(value)
    except (TypeError, ValueError):
        mb = float("nan")
    if not mb >= 0 or isinstance(value, bool):
        raise UserError(f"paths.scratch_min_free_mb must be a number of MB, at least 0, not {value!r}")
    return mb


def _check_audio_std(mode: str) -> None:
    """UserError unless `mode` is an audio normalisation compute_stats knows."""
    if mode not in AUDIO_STD_MODES:
        raise UserError(f"features.audio_std must be {' or '.join(AUDIO_STD_MODES)}, got {mode!r}")


def compute_stats(
    anim: np.ndarray, audio: np.ndarray, mask: np.ndarray, num_joints: int, eps: float = 1e-5,
    chunk: int = 65536, audio_std: str = "pooled",
) -> dict[str, np.ndarray]:
    """Normalisation statistics over the masked frames (docs/features.md); see `stats_from_moments`."""
    _check_audio_std(audio_std)
    runs = mask_runs(mask)
    return stats_from_moments([moments(anim[a:b], chunk) for a, b in runs],
                              [moments(audio[a:b], chunk) for a, b in runs], num_joints, eps, audio_std)


def stats_from_moments(
    anim_parts: list[Moments], audio_parts: list[Moments], num_joints: int, eps: float = 1e-5,
    audio_std: str = "pooled",
) -> dict[str, np.ndarray]:
    """Normalisation statistics from the moments of the training frames' pieces (docs/features.md).

    Input: per-dimension mean, one std per block over all of the block's values, centred on the block's
    overall mean: that is how the authors' released statistics are made (their lpos std equals the
    spread of the bone offsets themselves). Output (pose state y): per-dimension mean and std; constant
    dimensions (std below `eps`) get std 1 so that normalising them is a no-op. Audio: per-dimension
    mean; with audio_std "pooled", one std over all values of all bins, as in the authors' statistics
    (what their speech encoder was trained with), with "per_dim" each bin's own std.
    """
    _check_audio_std(audio_std)
    if not any(m.n for m in anim_parts):
        raise UserError("no training frames to compute normalisation statistics from")
    in_mean, in_msd = combine_moments(anim_parts, len(anim_parts[0].mean))
    in_std = np.empty(len(in_mean))
    for sl in block_slices(num_joints).values():
        in_std[sl] = _pooled_std(in_mean[sl], in_msd[sl])
    out_dim = output_dim(num_joints)
    out_std = np.sqrt(in_msd[:out_dim])
    a_mean, a_msd = combine_moments(audio_parts, len(audio_parts[0].mean))
    if audio_std == "pooled":
        a_std = np.full(len(a_mean), _pooled_std(a_mean, a_msd))
    else:
        a_std = np.sqrt(a_msd)
    return {
        "anim_input_mean": in_mean.astype(np.float32),
        "anim_input_std": np.where(in_std < eps, 1.0, in_std).astype(np.float32),
        "anim_output_mean": in_mean[:out_dim].astype(np.float32),
        "anim_output_std": np.where(out_std < eps, 1.0, out_std).astype(np.float32),
        "audio_input_mean": a_mean.astype(np.float32),
        "audio_input_std": np.where(a_std < eps, 1.0, a_std).astype(np.float32),
    }


def _sendfile(src: int, dst: int, count: int) -> int:
    return os.sendfile(dst, src, None, count)


def _read_write(src: int, dst: int, count: int) -> int:
    block = os.read(src, min(count, 1 << 24))
    done = os.write(dst, block) if block else 0
    if done < len(block):
        raise OSError(errno.ENOSPC, f"short write: {done} of {len(block)} bytes")
    return done


# copy_file_range within one file system (a reflink on some), sendfile across them (tmpfs to disk), else
# through a buffer here
_COPIES = tuple(w for w in (getattr(os, "copy_file_range", None), _sendfile if hasattr(os, "sendfile") else None,
                            _read_write) if w is not None)


def _copy_range(src: int, dst: int, count: int) -> int:
    """Copy up to `count` bytes from `src`'s position to `dst`'s, in the kernel where it can; the number copied."""
    for way in _COPIES:
        try:
            done = way(src, dst, count)
        except OSError as err:
            if way is _read_write or err.errno in WRITE_ERRNOS:
                raise
            continue  # this pair of files does not support that way (EXDEV, ENOSYS, ...)
        if done <= 0:
            raise OSError("the rows file ended early")
        return done
    raise AssertionError("unreachable: the buffered copy is always tried")


class NpyRows:
    """An .npy file written a block of rows at a time: the bytes np.save writes for their concatenation.

    The header is written first with zero rows and rewritten at `close` with the count: numpy pads every
    header so that its length does not depend on the first dimension, so the data never moves. The stage
    writes each take's rows as its worker returns them, while the workers go on, instead of holding the
    whole corpus (4.4 GB of pose rows for the full one) and writing it after the last take.
    """

    def __init__(self, path: Path, dtype: np.dtype, row_shape: tuple[int, ...]) -> None:
        self.dtype, self.row_shape, self.rows = np.dtype(dtype), tuple(row_shape), 0
        self._fp = open(path, "wb")
        self._data_at = self._header()

    def _header(self) -> int:
        self._fp.seek(0)
        np.lib.format.write_array_header_1_0(self._fp, {
            "descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
            "shape": (self.rows, *self.row_shape)})
        return self._fp.tell()

    def append(self, block: np.ndarray) -> None:
        """Write `block`'s rows (cast to the file's dtype) after those written so far."""
        if block.shape[1:] != self.row_shape:
            raise ValueError(f"rows of shape {block.shape[1:]} in a file of rows {self.row_shape}")
        np.ascontiguousarray(block, dtype=self.dtype).tofile(self._fp)
        self.rows += len(block)

    def append_file(self, rows: Rows) -> None:
        """Move the rows of a worker's raw file after those written so far (copied in the kernel; the file is
        removed)."""
        if np.dtype(rows.dtype) != self.dtype or tuple(rows.shape[1:]) != self.row_shape:
            raise ValueError(f"rows of {rows.dtype} {rows.shape[1:]} in a file of {self.dtype.str} {self.row_shape}")
        self._fp.flush()
        with open(rows.path, "rb") as src:
            left = os.fstat(src.fileno()).st_size
            if left != int(np.prod(rows.shape)) * self.dtype.itemsize:
                raise ValueError(f"{rows.path}: {left} bytes for rows {rows.shape}")
            while left > 0:
                left -= _copy_range(src.fileno(), self._fp.fileno(), left)
        self._fp.seek(0, 2)
        rows.path.unlink()
        self.rows += rows.shape[0]

    def close(self) -> None:
        """Write the final row count into the header and close the file."""
        end = self._fp.seek(0, 2)
        if self._header() != self._data_at:  # cannot happen with numpy's padding; never leave a corrupt file
            raise RuntimeError("the .npy header changed length")
        self._fp.seek(end)
        self._fp.close()

    def __enter__(self) -> "NpyRows":
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._fp.closed:
            self._fp.close()


def build(cfg: Mapping[str, Any], manifest_path: Path, out_dir: Path) -> pd.DataFrame:
    """Run the whole stage; returns the clip table."""
    if not manifest_path.exists():
        raise UserError("manifest not found (run the ingest stage first)", manifest_path)
    audio_std = str(cfg["features"]["audio_std"])
    _check_audio_std(audio_std)  # before minutes of extraction, not after
    min_free_mb = _min_free_mb(cfg["paths"]["scratch_min_free_mb"])
    manifest = pd.read_csv(manifest_path)
    rows = manifest.to_dict("records")
    if not rows:
        raise UserError("the manifest lists no takes", manifest_path)
    workers = worker_count(cfg["features"]["workers"], "features.workers", len(rows))
    metas: list[dict[str, Any]] = []
    lengths: list[int] = []
    root_pos: list[np.ndarray] = []
    root_rot: list[np.ndarray] = []
    parts: list[tuple[Moments, Moments]] = []
    bar = tqdm(total=len(rows), desc="features", unit="take", file=sys.stderr)
    if workers > 1:
        audio_mod.warm_librosa()  # one process fills numba's cache; the workers only read it
    with atomic_dir(out_dir) as tmp, contextlib.ExitStack() as files:
        spill = None
        if workers > 1:
            spill = files.enter_context(scratch_dir(cfg["paths"]["scratch"], "zeggs-features-rows", tmp, min_free_mb))
            log.info("the workers hand their rows over in %s", spill.parent)
        jobs = [(r, cfg, spill) for r in rows]
        anim_rows = audio_rows = None
        with results_in_order(_worker, jobs, workers, "features.workers") as results:
            for result in results:
                for c in result:
                    if anim_rows is None:
                        anim_rows = files.enter_context(NpyRows(tmp / "anim.npy", c.anim.dtype, c.anim.shape[1:]))
                        audio_rows = files.enter_context(
                            NpyRows(tmp / "audio.npy", c.audio.dtype, c.audio.shape[1:]))
                    for out, part in ((anim_rows, c.anim), (audio_rows, c.audio)):
                        if isinstance(part, Rows):
                            out.append_file(part)
                        else:
                            out.append(part)
                    metas.append(c.meta)
                    lengths.append(len(c.anim))
                    root_pos.append(c.root_pos)
                    root_rot.append(c.root_rot)
                    if c.stats is not None:
                        parts.append(c.stats)
                bar.update()
        bar.close()
        anim_rows.close()
        audio_rows.close()

        first = bvh_mod.read_bvh(rows[0]["bvh"])
        num_joints = len(first.names)
        starts = np.cumsum([0] + lengths)
        table = pd.DataFrame(metas)
        table["start"], table["stop"] = starts[:-1], starts[1:]
        table = table[CLIP_COLUMNS]
        stats = stats_from_moments([a for a, _ in parts], [b for _, b in parts], num_joints, audio_std=audio_std)
        np.save(tmp / "root_pos.npy", np.concatenate(root_pos))
        np.save(tmp / "root_rot.npy", np.concatenate(root_rot))
        table.to_csv(tmp / "clips.csv", index=False)
        (tmp / "skeleton.json").write_text(json.dumps({
            "names": list(first.names), "parents": [int(p) for p in first.parents],
            "offsets": np.asarray(first.offsets).tolist(), "fps": float(cfg["data"]["fps"]),
            "blocks": {k: [v.start, v.stop] for k, v in block_slices(num_joints).items()},
        }, indent=1))
        np.savez(tmp / "stats.npz", **stats)
    log.info("wrote %d clips, %d frames (%s) to %s", len(table), int(starts[-1]), ", ".join(BLOCKS), out_dir)
    return table
