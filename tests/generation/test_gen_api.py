"""The Python API and the written outputs: shapes, anchoring, first pose, read-back by two parsers,
reproducibility, blending, transitions, PCA, label and embedding inputs."""
from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import UserError
from pipeline.generation.style import encode_examples, load_labels
from pipeline.motion import bvh as bvh_mod

from tests.generation.conftest import NAMES


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_generate_returns_arrays_anchored_at_the_origin(gen, ws) -> None:
    [res] = gen.generate(ws.talk, str(ws.happy), seed=3)
    frames = len(gen.speech(ws.talk))
    assert frames == 180  # 3 s of audio at 60 fps
    assert res.pose.shape == (frames, gen.model.layout.output_dim)
    assert res.quats.shape == (frames, len(NAMES), 4) and res.positions.shape == (frames, len(NAMES), 3)
    assert res.embedding.shape == (gen.model.style_dim,)
    np.testing.assert_allclose(res.root_pos[0], 0.0)
    np.testing.assert_allclose(res.root_rot[0], [1, 0, 0, 0])
    assert np.isfinite(res.pose).all()
    # frame 0 is the style example's first frame (its local pose, re-anchored)
    ex = gen.example(ws.happy)
    np.testing.assert_allclose(res.pose[0], ex.anim[0, : len(res.pose[0])], rtol=1e-6)


def test_first_pose_mean_is_the_training_mean(gen, ws) -> None:
    [res] = gen.generate(ws.talk, str(ws.happy), seed=3, first_pose="mean")
    np.testing.assert_allclose(res.pose[0], gen.model.anim_output_mean.numpy(), rtol=1e-6)
    [other] = gen.generate(ws.talk, str(ws.happy), seed=3, first_pose=str(ws.sad))
    np.testing.assert_allclose(other.pose[0], gen.example(ws.sad).anim[0, : len(res.pose[0])], rtol=1e-5, atol=1e-5)


def test_written_bvh_reads_back_with_bvhtoolbox_and_our_reader(gen, ws, tmp_path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import bvhtoolbox
    [res] = gen.generate(ws.talk, str(ws.happy), seed=3)
    [path] = gen.write([res], tmp_path / "talk_happy.bvh", ws.talk)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["talk_happy.bvh", "talk_happy.npy", "talk_happy.wav"]
    assert (tmp_path / "talk_happy.wav").read_bytes() == ws.talk.read_bytes()
    np.testing.assert_array_equal(np.load(tmp_path / "talk_happy.npy"), res.embedding)

    ours = bvh_mod.read_bvh(path)
    assert ours.names == NAMES and ours.n_frames == len(res.pose)
    assert ours.frame_time == pytest.approx(1 / 60, rel=1e-5)
    quats, positions = bvh_mod.bvh_to_local(ours)
    # rotations survive the Euler text round trip (6 decimals)
    unit = res.quats / np.linalg.norm(res.quats, axis=-1, keepdims=True)
    assert np.abs(np.sum(quats * unit, axis=-1)).min() > 1 - 1e-10
    np.testing.assert_allclose(positions[:, 0], res.positions[:, 0], atol=2e-6)

    mocap = bvhtoolbox.Bvh(path.read_text())
    assert mocap.nframes == len(res.pose)
    assert mocap.frame_time == pytest.approx(1 / 60, rel=1e-4)
    assert [j.name for j in mocap.get_joints()] == NAMES
    z, y, x = (np.array(mocap.frames_joint_channels("Spine2", [f"{a}rotation" for a in "ZYX"]), float).T)
    np.testing.assert_allclose(np.stack([z, y, x], -1), ours.motion[:, ours.channel_slices()[3]], atol=1e-6)
    text = path.read_text()
    assert text.count("End Site") == 3  # the style example's End Sites are kept


def test_same_seed_same_bytes_different_seed_differs(gen, ws, tmp_path) -> None:
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        gen.write(gen.generate(ws.talk, str(ws.happy), seed=seed), tmp_path / name / "out.bvh", ws.talk)
    a, b, c = (_digest(tmp_path / n) for n in "abc")
    assert a == b
    assert a["out.bvh"] != c["out.bvh"] and a["out.npy"] != c["out.npy"]
    assert a["out.wav"] == c["out.wav"]
    # temperature 0 is the posterior mean: the seed no longer matters
    r0 = gen.generate(ws.talk, str(ws.happy), seed=1, temperature=0.0)[0]
    r1 = gen.generate(ws.talk, str(ws.happy), seed=2, temperature=0.0)[0]
    np.testing.assert_array_equal(r0.pose, r1.pose)


def test_samples_use_consecutive_seeds(gen, ws, tmp_path) -> None:
    many = gen.generate(ws.talk, str(ws.happy), seed=10, samples=3)
    assert [r.seed for r in many] == [10, 11, 12]
    single = gen.generate(ws.talk, str(ws.happy), seed=11)[0]
    np.testing.assert_array_equal(many[1].embedding, single.embedding)
    np.testing.assert_allclose(many[1].pose, single.pose, atol=1e-4)
    paths = gen.write(many, tmp_path / "s.bvh", ws.talk)
    assert [p.name for p in paths] == ["s_0.bvh", "s_1.bvh", "s_2.bvh"]


def test_samples_in_streams_are_the_takes_of_one_stream(ws) -> None:
    from pipeline.generation.generator import Generator, generate_options

    takes = {}
    for streams in (1, 3):
        gen = Generator(None, generate_options([f"checkpoint={ws.checkpoint}", f"streams={streams}"]))
        assert gen.decoder.streams == streams
        takes[streams] = gen.generate(ws.talk, str(ws.happy), seed=10, samples=3)
    # the same takes in the same order; a part of one row is another product shape (the last digits move)
    assert [r.seed for r in takes[3]] == [10, 11, 12]
    for a, b in zip(takes[1], takes[3]):
        np.testing.assert_array_equal(a.embedding, b.embedding)
        np.testing.assert_allclose(b.pose, a.pose, atol=1e-4)
        np.testing.assert_allclose(b.root_pos, a.root_pos, atol=1e-3)
    assert np.ptp(np.stack([r.pose for r in takes[1]]), axis=0).max() > 1e-2  # three different takes
    with pytest.raises(UserError, match="generate.streams"):
        Generator(None, generate_options([f"checkpoint={ws.checkpoint}", "streams=0"]))


def test_blend_embedding_is_the_weighted_mix_of_the_draws(gen, ws) -> None:
    [mix] = gen.generate(ws.talk, [str(ws.happy), str(ws.sad)], weights=[3, 1], seed=5, temperature=0.0)
    mu, _ = encode_examples(gen.model, [gen.example(ws.happy).anim, gen.example(ws.sad).anim])
    np.testing.assert_allclose(mix.embedding, 0.75 * mu[0] + 0.25 * mu[1], rtol=1e-5, atol=1e-6)
    [only] = gen.generate(ws.talk, [str(ws.happy), str(ws.sad)], weights=[1, 0], seed=5, temperature=0.0)
    [happy] = gen.generate(ws.talk, str(ws.happy), seed=5, temperature=0.0)
    np.testing.assert_allclose(only.pose, happy.pose, atol=1e-5)
    assert not np.allclose(mix.pose, happy.pose, atol=1e-3)


def test_transition_changes_style_over_time(gen, ws) -> None:
    [res] = gen.generate(ws.talk, [str(ws.happy), str(ws.sad)], transitions=[0, 1.5], blend_seconds=0.5, seed=5,
                         temperature=0.0)
    mu, _ = encode_examples(gen.model, [gen.example(ws.happy).anim, gen.example(ws.sad).anim])
    assert res.embedding.shape == (180, gen.model.style_dim)
    np.testing.assert_allclose(res.embedding[:70], np.broadcast_to(mu[0], (70, mu.shape[1])), atol=1e-5)
    np.testing.assert_allclose(res.embedding[106:], np.broadcast_to(mu[1], (74, mu.shape[1])), atol=1e-5)
    # the first 75 frames (before the blend starts) match the happy-only take exactly
    [happy] = gen.generate(ws.talk, str(ws.happy), seed=5, temperature=0.0)
    np.testing.assert_allclose(res.pose[:75], happy.pose[:75], atol=1e-5)
    assert not np.allclose(res.pose[150:], happy.pose[150:], atol=1e-3)


def test_pca_control_moves_the_embedding_along_a_component(gen, ws) -> None:
    [base] = gen.generate(ws.talk, str(ws.happy), seed=5)
    [moved] = gen.generate(ws.talk, str(ws.happy), seed=5, pca_component=0, pca_amount=2.0)
    pca = gen.pca()  # default bank: the label table's training windows
    np.testing.assert_allclose(pca.project(moved.embedding) - pca.project(base.embedding),
                               np.eye(len(pca.std))[0] * 2.0, atol=1e-4)
    assert not np.allclose(moved.pose, base.pose, atol=1e-3)
    # a bank of BVH clips works too
    clip_pca = gen.pca([str(ws.happy), str(ws.sad), str(ws.alien).replace("alien", "happy")])
    assert clip_pca.components.shape == (gen.model.style_dim,) * 2


def test_label_and_saved_embedding_inputs(gen, ws, tmp_path) -> None:
    table = load_labels(ws.labels)
    [lab] = gen.generate(ws.talk, "Happy", seed=5, temperature=0.0)
    np.testing.assert_allclose(lab.embedding, table.mu[table.labels.index("Happy")], rtol=1e-6)
    assert lab.template is None  # no example clip: the model's own skeleton is written
    # an embedding saved by one run reproduces that run's motion exactly
    [first] = gen.generate(ws.talk, str(ws.happy), seed=9, first_pose="mean")
    gen.write([first], tmp_path / "a.bvh", ws.talk)
    [again] = gen.generate(ws.talk, str(tmp_path / "a.npy"), seed=123, first_pose="mean")
    np.testing.assert_array_equal(again.pose, first.pose)
    [arr] = gen.generate(ws.talk, np.load(tmp_path / "a.npy"), first_pose="mean")
    np.testing.assert_array_equal(arr.pose, first.pose)


def test_frame_range_selects_the_example_frames(gen, ws) -> None:
    ex = gen.example(ws.happy, "20 170")
    full = gen.example(ws.happy)
    assert ex.frames == (20, 170) and len(ex.anim) == 150
    [res] = gen.generate(ws.talk, str(ws.happy), frames="20 170", seed=1)
    np.testing.assert_allclose(res.pose[0], ex.anim[0, : res.pose.shape[1]], rtol=1e-6)
    # positions and rotations of the cut are those of frame 20 of the whole clip
    np.testing.assert_allclose(ex.anim[0, 6:6 + 9 * len(NAMES)], full.anim[20, 6:6 + 9 * len(NAMES)], atol=1e-4)


def test_long_audio_in_small_chunks_equals_one_chunk(ws, tmp_path) -> None:
    from pipeline.generation.generator import Generator, generate_options

    from tests.generation.conftest import write_speech

    long = write_speech(tmp_path / "long.wav", 12.0, 3)
    small = Generator(None, generate_options([f"checkpoint={ws.checkpoint}", "chunk_frames=50"]))
    big = Generator(None, generate_options([f"checkpoint={ws.checkpoint}", "chunk_frames=2000"]))
    a = small.generate(long, str(ws.happy), seed=2)[0]
    b = big.generate(long, str(ws.happy), seed=2)[0]
    assert len(a.pose) == 720
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-5)
    np.testing.assert_allclose(a.root_pos, b.root_pos, atol=1e-4)


@pytest.mark.parametrize("attr,frames,match", [
    ("short", None, "style example too short: 60 frames, the minimum is 128"),
    ("happy", "100 150", "style example too short: 50 frames"),
    ("alien", None, "different skeleton"),
    ("garbage_bvh", None, "garbage.bvh"),
])
def test_bad_style_clips_are_user_errors(gen, ws, attr, frames, match) -> None:
    with pytest.raises(UserError, match=match) as err:
        gen.generate(ws.talk, str(getattr(ws, attr)), frames=frames)
    assert "\n" not in str(err.value)


def test_bad_audio_and_checkpoint_are_user_errors(gen, ws, tmp_path) -> None:
    from pipeline.generation.generator import Generator, generate_options

    with pytest.raises(UserError, match="garbage.wav"):
        gen.generate(ws.garbage_wav, str(ws.happy))
    with pytest.raises(UserError, match="checkpoint not found"):
        Generator(None, generate_options([f"checkpoint={tmp_path / 'none.pt'}"]))
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="cannot read checkpoint"):
        Generator(None, generate_options([f"checkpoint={bad}"]))
    with pytest.raises(UserError, match="style embedding has shape"):
        gen.generate(ws.talk, np.zeros(3))


def test_checkpoint_as_train_writes_it_gives_the_same_take(gen, ws, tmp_path) -> None:
    from pipeline.generation.generator import Generator, generate_options

    from tests.generation.conftest import save_checkpoint

    path = save_checkpoint(tmp_path / "m" / "checkpoint.pt", ws.model, layout="train")
    other = Generator(None, generate_options([f"checkpoint={path.parent}"]))  # a folder means its checkpoint.pt
    a = other.generate(ws.talk, str(ws.happy), seed=4)[0]
    b = gen.generate(ws.talk, str(ws.happy), seed=4)[0]
    np.testing.assert_array_equal(a.pose, b.pose)
