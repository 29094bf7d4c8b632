"""The gaze target at generation (generate.gaze_target): straight ahead, or the first-pose clip's median
look-at point (the authors' generation, docs/features.md), on a clip whose answer is known by hand."""
from __future__ import annotations

import numpy as np
import pytest
from tests.generation.conftest import END_SITES, NAMES, OFFSETS, PARENTS

from pipeline.errors import UserError
from pipeline.generation.generator import Generator, generate_options
from pipeline.motion import bvh as bvh_mod
from pipeline.motion import rotations as R

FRAMES, SPEED = 129, 30.0  # the root walks +z at 30 cm/s; the median frame is 64, 64/60 s in: 32 cm ahead


def _head_turned_clip(path):
    """Hips facing +z, walking +z; the head turned 90 degrees left (its +z is world +x); no other rotation."""
    euler = np.zeros((FRAMES, len(NAMES), 3))
    euler[:, NAMES.index("Head"), 1] = 90.0  # ZYX channels: the yaw is the middle one
    quats = R.quat_from_euler(euler, "ZYX")
    pos = np.broadcast_to(OFFSETS, (FRAMES, len(NAMES), 3)).copy()
    pos[:, 0] = np.stack([np.full(FRAMES, 12.0), np.full(FRAMES, 95.0), -40.0 + SPEED * np.arange(FRAMES) / 60.0], -1)
    bvh_mod.write_bvh(path, bvh_mod.local_to_bvh(NAMES, PARENTS, OFFSETS, quats, pos, 1 / 60, end_sites=END_SITES))
    return path


def _gen(ws, mode):
    return Generator(None, generate_options([f"checkpoint={ws.checkpoint}", f"gaze_target={mode}"]))


def test_clip_gaze_is_its_median_look_at_point_in_the_first_frames_root_space(gen, ws, tmp_path):
    clip = _head_turned_clip(tmp_path / "turned.bvh")
    # look-at points: root_t + 100 cm along +x; median over the clip, seen from frame 0's root (at the origin)
    expected = [100.0, 0.0, SPEED * 64 / 60]
    pose, gaze = gen.start_state(str(clip), [])
    np.testing.assert_allclose(gaze, expected, atol=1e-4)
    pose_ex, gaze_ex = gen.start_state("example", [gen.posterior(str(clip))])
    np.testing.assert_allclose(gaze_ex, expected, atol=1e-4)
    np.testing.assert_allclose(pose_ex, pose, atol=1e-5)
    assert gen.start_state("mean", [gen.posterior(str(clip))])[1] is None


def test_generation_gazes_at_the_first_pose_clips_target_when_asked(ws, tmp_path):
    clip = _head_turned_clip(tmp_path / "turned.bvh")
    authors, ahead = _gen(ws, "first_pose"), _gen(ws, "ahead")
    [a] = authors.generate(ws.talk, str(ws.happy), first_pose=str(clip), seed=2, temperature=0)
    [b] = ahead.generate(ws.talk, str(ws.happy), first_pose=str(clip), seed=2, temperature=0)
    speech = authors.speech(ws.talk)
    pose0 = authors.first_pose(str(clip), [])
    [ref] = authors.run(speech[None], a.embedding[None], pose0[None], np.array([100.0, 0.0, SPEED * 64 / 60]))
    np.testing.assert_allclose(a.pose, ref["pose"], atol=1e-5)
    [fwd] = authors.run(speech[None], a.embedding[None], pose0[None])  # the default: 100 cm straight ahead
    np.testing.assert_allclose(b.pose, fwd["pose"], atol=1e-5)
    assert np.abs(a.pose - b.pose).max() > 1e-3
    # from the mean pose there is no clip to look from: both modes gaze straight ahead
    [m1] = authors.generate(ws.talk, str(ws.happy), first_pose="mean", seed=2, temperature=0)
    [m2] = ahead.generate(ws.talk, str(ws.happy), first_pose="mean", seed=2, temperature=0)
    np.testing.assert_array_equal(m1.pose, m2.pose)


def test_unknown_gaze_target_is_a_user_error(ws):
    with pytest.raises(UserError, match="gaze_target"):
        _gen(ws, "sideways").generate(ws.talk, str(ws.happy))
