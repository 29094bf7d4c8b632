"""Parity with the authors' generation: an imported stand-in release (the real speech encoder, random v1-size
decoder and style encoder in their format), generated with the paper settings, against an independent
step-by-step computation of their procedure (docs/features.md and docs/authors.md), written here from that
description with rotation matrices (scipy), the stand-in modules' own forward passes and the imported
style and speech encoders. Both sides share only the BVH reader, the feature extraction and the audio front end.
"""
from __future__ import annotations

import numpy as np
import pytest
import soundfile as sf
import torch
import torch.nn.functional as F
from tests.model.authors_release import v1_stand_ins, write_release, write_zeggs_take
from scipy.spatial.transform import Rotation

from pipeline.generation.generator import Generator, generate_options
from pipeline.commands.importer import main as importer_main
from pipeline.motion import bvh as bvh_mod
from pipeline.motion.features import block_slices, extract

TOLERANCE_CM = 0.1  # per joint, every frame (the bar)


def _wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]]).as_matrix()


def _ltxy_to_matrix(xy: np.ndarray) -> np.ndarray:
    """docs/features.md: normalise x, z = x cross y, y = z cross x (columns x, y, z)."""
    x = xy[..., 0:3] / np.linalg.norm(xy[..., 0:3], axis=-1, keepdims=True)
    z = np.cross(x, xy[..., 3:6])
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _global_positions(rot: np.ndarray, pos: np.ndarray, parents) -> np.ndarray:
    """Forward kinematics with matrices: local rotations (T, J, 3, 3), local positions (T, J, 3)."""
    g_rot, g_pos = np.empty_like(rot), np.empty_like(pos)
    for j, p in enumerate(parents):
        if p < 0:
            g_rot[:, j], g_pos[:, j] = rot[:, j], pos[:, j]
        else:
            g_rot[:, j] = g_rot[:, p] @ rot[:, j]
            g_pos[:, j] = g_pos[:, p] + np.einsum("tij,tj->ti", g_rot[:, p], pos[:, j])
    return g_pos


def authors_generation(model, decoder, speech_raw: np.ndarray, style_anim: np.ndarray, first: dict, parents,
                       dt: float) -> np.ndarray:
    """Their generation from the documented procedure; returns world joint positions (T, J, 3) in the clip's space."""
    n_joints = len(parents)
    sl = block_slices(n_joints)

    def f64(t):
        return t.detach().double().numpy()

    in_mean, in_std = f64(model.anim_input_mean), f64(model.anim_input_std)
    in_std = np.where(in_std < 1e-8, 1.0, in_std)
    out_mean, out_std = f64(model.anim_output_mean), f64(model.anim_output_std)
    a_mean, a_std = f64(model.audio_input_mean), f64(model.audio_input_std)
    with torch.no_grad():
        # style: the raw gaze set to 0, then normalised; the posterior mean
        a = style_anim.astype(np.float64).copy()
        a[:, sl["gaze"]] = 0.0
        mu, _ = model.style_encoder(torch.tensor((a - in_mean) / in_std, dtype=torch.float32)[None])
        style = mu[0]
        speech = model.speech_encoder(torch.tensor((speech_raw - a_mean) / a_std, dtype=torch.float32)[None])[0]
    # the character starts where the first-pose clip's frame 0 is, gazing at that clip's median look-at point
    pos, rot, target = first["root_pos"], first["root_rot"], first["gaze_target"]
    y = first["pose"].astype(np.float64)

    def pose_input(y: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> torch.Tensor:
        gaze = rot.T @ (target - pos)
        return torch.tensor((np.concatenate([y, gaze]) - in_mean) / in_std, dtype=torch.float32)

    rd, cs = decoder.recurrent_decoder, decoder.cell_state_encoder
    layers, hidden = rd.layer1.num_layers, rd.layer1.hidden_size
    with torch.no_grad():
        x0 = torch.cat([pose_input(y, pos, rot), style])
        h = cs.layer2(F.elu(cs.layer1(F.elu(cs.layer0(x0)))))
        state = h.reshape(layers, 1, hidden)
    poses, root_pos, root_rot = [y], [pos], [rot]
    for t in range(1, len(speech_raw)):
        with torch.no_grad():
            x = torch.cat([pose_input(y, pos, rot), speech[t], style])
            hid = F.elu(rd.layer0(x))
            out, state = rd.layer1(torch.cat([hid, x])[None, None], state)
            y = rd.layer2(out[0, 0]).double().numpy() * out_std + out_mean
        # velocities are in the previous frame's root space: move, then turn (angle-axis rate)
        vel, vrt = y[sl["root_vel"]], y[sl["root_vrt"]]
        pos = pos + rot @ (vel * dt)
        rot = Rotation.from_rotvec(rot @ (vrt * dt)).as_matrix() @ rot
        poses.append(y)
        root_pos.append(pos)
        root_rot.append(rot)
    poses, root_pos, root_rot = np.stack(poses), np.stack(root_pos), np.stack(root_rot)
    frames = len(poses)
    local_rot = _ltxy_to_matrix(poses[:, sl["ltxy"]].reshape(frames, n_joints, 6))
    local_pos = poses[:, sl["lpos"]].reshape(frames, n_joints, 3)
    local_rot[:, 0] = root_rot @ local_rot[:, 0]  # the Hips relative to the character root
    local_pos[:, 0] = root_pos + np.einsum("tij,tj->ti", root_rot, local_pos[:, 0])
    return _global_positions(local_rot, local_pos, parents)


@pytest.fixture(scope="module")
def parity_case(official_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("parity")
    # gain 2: at PyTorch's default init the random network is so contractive that even the two differences
    # below move the motion by 0.1-0.8 cm only; doubled, they move it by about 10 cm while parity holds to 1e-4 cm
    decoder, style = v1_stand_ins(seed=11, gain=2.0)
    folder = write_release(root / "release", official_dir, decoder, style)
    importer_main([f"release={folder}", f"out={root / 'imported'}"])
    wav = root / "talk.wav"
    rng = np.random.default_rng(3)
    t = np.arange(int(1.5 * 16000)) / 16000
    env = np.clip(np.sin(2 * np.pi * 3.5 * t), 0, None) ** 2
    sf.write(str(wav),
             (0.3 * env * (np.sin(2 * np.pi * 170 * t) + 0.3 * rng.standard_normal(t.size))).astype(np.float32),
             16000, subtype="PCM_16")
    clip = write_zeggs_take(root / "style.bvh", 200, seed=7, yaw=35.0)
    options = generate_options([f"checkpoint={root / 'imported' / 'checkpoint.pt'}"], "paper")
    return Generator(None, options), decoder, wav, clip


def _ours_world(gen, res) -> np.ndarray:
    rot = _wxyz_to_matrix(res.quats)
    return _global_positions(rot, res.positions, gen.skeleton.parents)


def test_generation_matches_the_authors_procedure_within_a_millimetre(parity_case):
    gen, decoder, wav, clip = parity_case
    [res] = gen.generate(wav, str(clip), temperature=0, seed=1)  # paper settings; temperature 0: posterior mean
    ours = _ours_world(gen, res)

    bvh = bvh_mod.read_bvh(clip)
    quats, positions = bvh_mod.bvh_to_local(bvh)
    f = gen.cfg.features
    feats = extract(quats, positions, bvh.parents, bvh.names, gen.model.dt, spine_joint=f.spine_joint,
                    head_joint=f.head_joint, gaze_distance=float(f.gaze_distance))
    y_dim = gen.model.layout.output_dim
    first = {"pose": feats.anim[0, :y_dim], "root_pos": feats.root_pos[0],
             "root_rot": _wxyz_to_matrix(feats.root_rot[0]), "gaze_target": feats.gaze_target}
    speech = gen.speech(wav)
    theirs = authors_generation(gen.model, decoder, speech, feats.anim, first, list(bvh.parents), gen.model.dt)
    # their output is in the clip's space; ours starts at the origin facing +z: re-anchor theirs the same way
    theirs = np.einsum("ij,tkj->tki", first["root_rot"].T, theirs - first["root_pos"])
    assert ours.shape == theirs.shape == (90, 75, 3)
    err = np.linalg.norm(ours - theirs, axis=-1)
    print(f"parity: max {err.max():.5f} cm, mean {err.mean():.5f} cm")
    # the take moves: a parity of nothing would prove nothing
    assert np.linalg.norm(theirs[-1] - theirs[0], axis=-1).max() > 5.0
    assert err.max() < TOLERANCE_CM, f"max {err.max():.4f} cm, mean {err.mean():.4f} cm"

    # Each of the two differences outside the networks (docs/features.md) alone breaks parity by far more.
    gen.model.gaze_zero = "normalised"
    try:
        [old_style] = gen.generate(wav, str(clip), temperature=0, seed=1)
    finally:
        gen.model.gaze_zero = "raw"
    gen.cfg.generate.gaze_target = "ahead"
    try:
        [old_gaze] = gen.generate(wav, str(clip), temperature=0, seed=1)
    finally:
        gen.cfg.generate.gaze_target = "first_pose"
    for name, other in (("gaze zeroed after normalisation", old_style), ("gaze target ahead", old_gaze)):
        off = np.linalg.norm(_ours_world(gen, other) - theirs, axis=-1)
        print(f"{name}: max {off.max():.2f} cm, mean {off.mean():.2f} cm")
        assert off.max() > 20 * TOLERANCE_CM, name
