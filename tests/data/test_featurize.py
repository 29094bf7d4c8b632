"""The features stage on a tiny hand-made corpus: layout, mirroring, train-only statistics, decoding."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import soundfile as sf

from pipeline.config import compose
from pipeline.data import featurize
from pipeline.motion import rotations as R
from pipeline.motion.bvh import bvh_to_local, local_to_bvh, read_bvh, write_bvh
from pipeline.errors import UserError
from pipeline.motion.features import block_slices, decode, input_dim
from pipeline.motion.kinematics import fk
from pipeline.motion.mirror import mirror
from omegaconf import OmegaConf

NAMES = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftArm", "LeftHand", "RightArm", "RightHand"]
PARENTS = np.array([-1, 0, 1, 2, 3, 4, 3, 6, 3, 8])
OFFSETS = np.array([[0, 100, 0], [0, 10, 0], [0, 10, 0], [0, 10, 0], [0, 15, 0], [0, 10, 2],
                    [15, 5, 0], [25, 0, 0], [-15, 5, 0], [-26, 0, 0]], dtype=float)


def write_take(folder, take: str, seconds: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    frames = int(seconds * 60)
    t = np.arange(frames)[:, None, None] / 60.0
    euler = 20 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, (1, len(NAMES), 3)) * t
                        + rng.uniform(0, 6, (1, len(NAMES), 3)))
    quats = R.quat_from_euler(euler, "ZYX")
    pos = np.broadcast_to(OFFSETS, (frames, len(NAMES), 3)).copy()
    pos[:, 0, 0] += 5 * np.sin(t[:, 0, 0])
    write_bvh(folder / f"{take}.bvh", local_to_bvh(NAMES, PARENTS, OFFSETS, quats, pos, 1 / 60))
    sr = 48000
    wave = 0.1 * rng.standard_normal(int(seconds * sr)) * (np.sin(np.linspace(0, 20, int(seconds * sr))) > 0)
    sf.write(folder / f"{take}.wav", wave, sr, subtype="PCM_16")
    style = take.split("_")[1]
    return {"take": take, "style": style, "bvh": str(folder / f"{take}.bvh"), "wav": str(folder / f"{take}.wav"),
            "frames": frames, "seconds": seconds, "split": "train"}


@pytest.fixture()
def corpus(tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    rows = [write_take(raw, "001_Happy_0_x_1_0", 3.0, 0), write_take(raw, "002_Happy_1_x_1_0", 2.0, 1),
            write_take(raw, "003_Speech_0_x_1_0", 2.5, 2)]
    rows[1]["split"] = "heldout"
    manifest = tmp_path / "manifest.csv"
    pd.DataFrame(rows).to_csv(manifest, index=False)
    cfg = OmegaConf.to_container(compose(["features.workers=1"]), resolve=True)
    cfg["features"]["stats_trim"] = 2
    return cfg, manifest, tmp_path / "features"


def test_layout_and_mirrored_clips(corpus) -> None:
    cfg, manifest, out = corpus
    table = featurize.build(cfg, manifest, out)
    assert len(table) == 6 and table["mirror"].sum() == 3
    assert table.loc[1, "clip"] == "001_Happy_0_mirror_x_1_0"
    anim = np.load(out / "anim.npy")
    speech = np.load(out / "audio.npy")
    J = len(NAMES)
    assert anim.shape == (table["stop"].iloc[-1], 6 + 15 * J + 3) and anim.dtype == np.float32
    assert speech.shape == (len(anim), 81)
    assert np.all(table["stop"] - table["start"] == np.repeat([180, 120, 150], 2))
    skel = json.loads((out / "skeleton.json").read_text())
    assert skel["names"] == NAMES and skel["parents"] == PARENTS.tolist()
    # A mirrored clip hears the same speech as its original.
    np.testing.assert_array_equal(speech[0:180], speech[180:360])


def test_two_workers_write_the_bytes_of_one(corpus, tmp_path) -> None:
    """With workers the rows reach the output through files the workers write (the spill folder): the same
    bytes as the rows of one process, and nothing of the spill left beside or inside the output."""
    cfg, manifest, out = corpus
    featurize.build(cfg, manifest, out)
    cfg["features"]["workers"] = 2
    two = tmp_path / "two" / "features"
    featurize.build(cfg, manifest, two)
    names = sorted(p.name for p in out.iterdir())
    assert sorted(p.name for p in two.iterdir()) == names
    for name in names:
        assert (two / name).read_bytes() == (out / name).read_bytes(), name
    assert [p.name for p in two.parent.iterdir()] == ["features"]


def test_clips_decode_to_their_takes(corpus) -> None:
    cfg, manifest, out = corpus
    table = featurize.build(cfg, manifest, out)
    anim, rp, rr = (np.load(out / f) for f in ("anim.npy", "root_pos.npy", "root_rot.npy"))
    quats, pos = bvh_to_local(read_bvh(pd.read_csv(manifest)["bvh"][0]))
    for row, (q_ref, p_ref) in zip(table.iloc[:2].itertuples(), [(quats, pos), mirror(quats, pos, NAMES)]):
        sl = slice(row.start, row.stop)
        q, p = decode(anim[sl].astype(np.float64), len(NAMES), rp[sl].astype(np.float64), rr[sl].astype(np.float64))
        _, g = fk(q, p, PARENTS)
        _, g_ref = fk(q_ref, p_ref, PARENTS)
        assert np.abs(g - g_ref).max() < 0.01  # float32 storage keeps 0.1 mm


def test_statistics_use_training_frames_only(corpus) -> None:
    cfg, manifest, out = corpus
    table = featurize.build(cfg, manifest, out)
    stats = dict(np.load(out / "stats.npz"))
    anim = np.load(out / "anim.npy")
    train = np.zeros(len(anim), bool)
    for r in table[table["split"] == "train"].itertuples():
        train[r.start + 2: r.stop - 2] = True
    np.testing.assert_allclose(stats["anim_input_mean"], anim[train].mean(0), rtol=1e-4, atol=1e-4)
    sl = block_slices(len(NAMES))["lpos"]
    np.testing.assert_allclose(stats["anim_input_std"][sl], anim[train][:, sl].astype(np.float64).std(), rtol=1e-4)
    assert len(np.unique(stats["anim_input_std"][sl])) == 1
    assert stats["anim_output_std"].shape == (6 + 15 * len(NAMES),)
    assert np.all(stats["anim_output_std"] > 0)  # constant dimensions are guarded


def test_speed_augmentation_adds_shorter_copies(corpus) -> None:
    cfg, manifest, out = corpus
    cfg["features"]["speed_ratios"] = [0.9]
    table = featurize.build(cfg, manifest, out)
    fast = table[table["speed"] == 0.9]
    slow = table[table["speed"] == 1.0]
    assert len(fast) == len(slow) == 6
    ratio = (fast["stop"] - fast["start"]).to_numpy() / (slow["stop"] - slow["start"]).to_numpy()
    np.testing.assert_allclose(ratio, 0.9, atol=0.02)


def test_missing_manifest_is_a_one_line_error(tmp_path) -> None:
    (tmp_path / "params.yaml").write_text(OmegaConf.to_yaml(compose()))
    out = subprocess.run([sys.executable, "-m", "pipeline.stages.features"], cwd=tmp_path, capture_output=True,
                         text=True)
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "manifest" in out.stderr
    assert not (tmp_path / "data" / "processed" / "features").exists()


@pytest.mark.parametrize("seed", range(5))
def test_moments_of_pieces_combine_to_the_whole(seed: int) -> None:
    """Per-clip moments (taken in the workers) combine to the mean and variance of all frames together."""
    rng = np.random.default_rng(seed)
    pieces = [rng.normal(rng.normal(0, 50), rng.uniform(0.1, 10), (int(rng.integers(0, 300)), 7)).astype(np.float32)
              for _ in range(int(rng.integers(1, 9)))]
    pieces.append(rng.normal(3, 1, (5, 7)).astype(np.float32))
    whole = np.concatenate(pieces).astype(np.float64)
    mean, msd = featurize.combine_moments([featurize.moments(p, chunk=64) for p in pieces], 7)
    np.testing.assert_allclose(mean, whole.mean(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(msd, whole.var(0), rtol=1e-10)


def test_mask_runs() -> None:
    mask = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    assert featurize.mask_runs(mask) == [(0, 2), (4, 5), (6, 9)]
    assert featurize.mask_runs(np.zeros(3, bool)) == []


@pytest.mark.parametrize("mode", ["pooled", "per_dim"])
def test_audio_std_modes(mode: str) -> None:
    rng = np.random.default_rng(3)
    audio = rng.normal(0, 1, (500, 81)) * np.linspace(0.01, 0.1, 81) + np.r_[np.full(80, 0.03), 9.2]
    anim = rng.normal(0, 1, (500, input_dim(len(NAMES)))).astype(np.float32)
    mask = np.ones(500, bool)
    mask[:50] = False  # statistics over the masked frames only
    stats = featurize.compute_stats(anim, audio.astype(np.float32), mask, len(NAMES), audio_std=mode)
    sub = audio[mask]
    expected = np.full(81, np.sqrt(sub.var(0).mean() + sub.mean(0).var())) if mode == "pooled" else sub.std(0)
    np.testing.assert_allclose(stats["audio_input_std"], expected, rtol=1e-4)
    np.testing.assert_allclose(stats["audio_input_mean"], sub.mean(0), rtol=1e-5)


def test_unknown_audio_std_mode_is_a_user_error() -> None:
    with pytest.raises(UserError, match="audio_std"):
        featurize.compute_stats(np.zeros((4, input_dim(len(NAMES))), np.float32),
                                np.zeros((4, 81), np.float32), np.ones(4, bool), len(NAMES), audio_std="bins")


def test_unknown_audio_std_is_refused_before_any_work(corpus, monkeypatch) -> None:
    cfg, manifest, out = corpus
    cfg["features"]["audio_std"] = "bins"

    def no_extraction(job):
        raise AssertionError("a take was extracted before the config was checked")

    monkeypatch.setattr(featurize, "_worker", no_extraction)
    with pytest.raises(UserError, match="features.audio_std must be pooled or per_dim, got 'bins'"):
        featurize.build(cfg, manifest, out)
    assert not out.exists()


def test_release_mirror_take_and_own_offsets_are_used(tmp_path) -> None:
    """A take whose manifest row names the release's mirror take gets that file's features as its mirrored
    clip (not a mirror made here); a take with other bone offsets keeps them in its features."""
    from pipeline.motion.features import extract

    raw = tmp_path / "raw"
    raw.mkdir()
    row = write_take(raw, "001_Happy_0_x_1_0", 2.0, 0)
    other = write_take(raw, "002_Happy_1_x_1_0", 2.0, 0)  # the same motion on a longer-armed skeleton
    longer = read_bvh(other["bvh"])
    longer.offsets = np.asarray(longer.offsets).copy()
    longer.offsets[7, 0] += 0.4  # LeftHand
    write_bvh(other["bvh"], longer)
    mirror_take = write_take(raw, "001_Happy_0_mirror_x_1_0", 2.0, 7)  # any motion: it must be this one's
    row.update(mirror="release", mirror_bvh=mirror_take["bvh"])
    other.update(mirror="self", mirror_bvh="")
    pd.DataFrame([row, other]).to_csv(tmp_path / "manifest.csv", index=False)
    cfg = OmegaConf.to_container(compose(["features.workers=1"]), resolve=True)
    cfg["features"]["stats_trim"] = 2
    table = featurize.build(cfg, tmp_path / "manifest.csv", tmp_path / "features")
    anim = np.load(tmp_path / "features" / "anim.npy")
    f = cfg["features"]
    b = read_bvh(mirror_take["bvh"])
    q, p = bvh_to_local(b)
    expected = extract(q, p, b.parents, b.names, 1 / 60, spine_joint=f["spine_joint"], head_joint=f["head_joint"],
                       gaze_distance=float(f["gaze_distance"])).anim
    m = table.set_index("clip").loc["001_Happy_0_mirror_x_1_0"]
    np.testing.assert_allclose(anim[m.start:m.stop], expected, atol=1e-5)
    a, o = (table.set_index("clip").loc[c] for c in ("001_Happy_0_x_1_0", "002_Happy_1_x_1_0"))
    lpos = block_slices(len(NAMES))["lpos"]
    diff = anim[o.start:o.stop, lpos] - anim[a.start:a.stop, lpos]
    assert np.abs(diff).max() > 0.3  # the LeftHand's own offset moved its local position


@pytest.fixture(params=["kernel", "buffer"])
def copy_ways(request, monkeypatch):
    """The kernel copies this machine has, or only the buffered copy (the last resort on other systems)."""
    if request.param == "buffer":
        monkeypatch.setattr(featurize, "_COPIES", (featurize._read_write,))
    return request.param


def test_npy_rows_writes_the_bytes_of_np_save(tmp_path, copy_ways) -> None:
    rng = np.random.default_rng(0)
    for counts, dtype in (((3, 0, 7, 1), np.float32), ((0,), np.float64), ((123456, 2), np.float32)):
        parts = [rng.normal(size=(n, 5, 2)).astype(dtype) for n in counts]
        with featurize.NpyRows(tmp_path / "a.npy", dtype, (5, 2)) as out:
            for k, part in enumerate(parts):  # in turn from memory and from a worker's raw file
                if k % 2:
                    rows = featurize._spill(part, tmp_path / f"part{k}.raw")
                    out.append_file(rows)
                    assert not rows.path.exists()
                else:
                    out.append(part)
            out.close()
        np.save(tmp_path / "b.npy", np.concatenate(parts))
        assert (tmp_path / "a.npy").read_bytes() == (tmp_path / "b.npy").read_bytes()
        assert np.load(tmp_path / "a.npy").shape == (sum(counts), 5, 2)
    with pytest.raises(ValueError, match="rows of shape"):
        with featurize.NpyRows(tmp_path / "c.npy", np.float32, (5, 2)) as out:
            out.append(np.zeros((2, 5, 3), np.float32))
    with pytest.raises(ValueError, match="bytes for rows"):
        with featurize.NpyRows(tmp_path / "c.npy", np.float32, (5, 2)) as out:
            rows = featurize._spill(np.zeros((4, 5, 2), np.float32), tmp_path / "short.raw")
            (tmp_path / "short.raw").write_bytes(b"\0" * 8)
            out.append_file(rows)


def test_a_scratch_folder_that_cannot_take_the_rows_is_one_user_error(tmp_path) -> None:
    """A file-size limit (EFBIG, as a full tmpfs gives ENOSPC) while a worker spills: a UserError naming the
    folder and the way out, and no partial file."""
    code = f"""
import resource, signal
from pathlib import Path
import numpy as np
from pipeline.data import featurize
from pipeline.errors import UserError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
try:
    featurize._spill(np.zeros((100, 1134), np.float32), Path({str(tmp_path)!r}) / "take.0.anim")
except UserError as err:
    print(err)
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith(f"{tmp_path}: cannot write a worker's rows here (File too large)")
    assert "paths.scratch: null" in run.stdout
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["abc", -1, None, True])
def test_a_bad_scratch_size_is_one_user_error_before_any_work(corpus, value) -> None:
    cfg, manifest, out = corpus
    cfg["paths"]["scratch_min_free_mb"] = value
    with pytest.raises(UserError, match="paths.scratch_min_free_mb must be a number of MB, at least 0, not"):
        featurize.build(cfg, manifest, out)
    assert not out.exists() and [p.name for p in out.parent.iterdir() if ".tmp-" in p.name] == []
