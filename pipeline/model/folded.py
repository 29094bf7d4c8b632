"""The training unroll with the decoder's affine parts folded (same maths as `ZeroEGGS.unroll`, differentiable).

`ZeroEGGS.unroll` feeds each frame the de-normalised 1131-d output, re-normalised, through the pose
columns of the input Linear and of the first GRU layer. All of that is affine in the top GRU state h, so
(as `pipeline.generation.decoder.FusedDecoder` does for inference) it folds, once per batch and inside
autograd, into one (4H x H) matrix applied to h. Per frame one matmul of h gives the folded pose input
of the next frame, the top layer's recurrent gates and the 4 root-velocity numbers the character update
needs; the 1131-d pose is decoded for all frames at once after the loop. For the tiny model that cuts
the per-frame matmul work about five-fold, and the per-frame weight gradients are again summed in one
product over all frames (`StepWeight`). The plain loop stays the reference (`ZeroEGGS.unroll`, tests
compare the two).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from pipeline.model import onednn
from pipeline.model.character import rotate_yaw_xz, safe_std, yaw_of
from pipeline.model.generator import StepWeight
from pipeline.motion.torch_rotations import quat_from_yaw


def _gru_update(gi: torch.Tensor, gh: torch.Tensor, h: torch.Tensor, hidden: int) -> torch.Tensor:
    """nn.GRU's update from input and recurrent gate pre-activations (r, z, n order), in fp32."""
    i_rz, i_n = gi.split((2 * hidden, hidden), dim=-1)
    h_rz, h_n = gh.split((2 * hidden, hidden), dim=-1)
    r, z = torch.sigmoid(i_rz + h_rz).chunk(2, dim=-1)
    n = torch.tanh(torch.addcmul(i_n, r, h_n))
    return torch.lerp(n, h, z)  # (1 - z) n + z h


def folded_unroll(model, speech: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor,
                  root_pos: torch.Tensor, root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
    """`ZeroEGGS.unroll` with the same arguments and outputs, computed through the folded weights."""

    batch, frames, _ = speech.shape
    if style.dim() == 2:
        style = style[:, None, :].expand(batch, frames, style.shape[-1])
    lay, dt = model.layout, model.dt
    dec = model.generator.decoder
    gru = dec.gru
    H, P, Y, L = dec.hidden_dim, lay.input_dim, lay.output_dim, dec.layers
    device = speech.device
    amp = torch.is_autocast_enabled(device.type)
    f32 = dec.out.weight.dtype  # the state and gate arithmetic stay at the parameters' precision under autocast
    step_dtype = torch.get_autocast_dtype(device.type) if amp else f32
    root_idx = torch.tensor([lay.root_vel.start, lay.root_vel.start + 1, lay.root_vel.start + 2,
                             lay.root_vrt.start + 1], device=device)  # velocity xyz, yaw rate

    with torch.autocast(device.type, enabled=False):  # the fold itself in fp32
        in_mean, in_std = model.anim_input_mean, safe_std(model.anim_input_std)
        out_mean, out_std = model.anim_output_mean, model.anim_output_std
        w_o, b_o = dec.out.weight.to(f32), dec.out.bias.to(f32)
        w_ih0 = gru.weight_ih_l0
        w_pose = torch.cat([dec.inp.weight[:, :P], w_ih0[:, H: H + P]])           # (4H, P)
        w_cond = torch.cat([dec.inp.weight[:, P:], w_ih0[:, H + P:]])             # (4H, D_c)
        b_cond = torch.cat([dec.inp.bias, gru.bias_ih_l0])
        scale = out_std / in_std[:Y]
        w_fold = onednn.linear(w_pose[:, :Y], (scale[:, None] * w_o).t())          # (4H, H)
        w_gaze = w_pose[:, Y:] / in_std[Y:]                                       # (4H, 3)
        b_fold = w_pose[:, :Y] @ ((b_o * out_std + out_mean - in_mean[:Y]) / in_std[:Y]) - w_gaze @ in_mean[Y:]
        w_root = out_std[root_idx, None] * w_o[root_idx]                          # (4, H) raw velocities
        b_root = b_o[root_idx] * out_std[root_idx] + out_mean[root_idx]
        w_hh_top = getattr(gru, f"weight_hh_l{L - 1}")
        b_hh_top = getattr(gru, f"bias_hh_l{L - 1}")
        # One matrix for everything the top state feeds per frame: next input (4H), own gates (3H), root (4).
        w_top = torch.cat([w_fold, w_hh_top, w_root]).to(step_dtype)
        b_top = torch.cat([torch.zeros_like(b_fold), b_hh_top, b_root])

    # Everything that does not depend on the previous output, for all frames at once.
    pre_cond = onednn.linear(torch.cat([speech, style], dim=-1), w_cond, b_cond).to(f32)  # (B, T, 4H)
    skip = dec.style_skip.weight.to(f32) if dec.style_skip is not None else None
    with torch.autocast(device.type, enabled=False):
        const = b_fold.expand(batch, frames - 2, -1) if frames > 2 else None
        if skip is not None and frames > 2:  # frame i's input sees the skip of frame i - 1's output
            skip_fold = w_pose[:, :Y] @ (scale[:, None] * skip)                  # (4H, D_e)
            const = const + style[:, 1:-1].to(f32) @ skip_fold.T
        root_skip = ((style.to(f32) @ (out_std[root_idx, None] * skip[root_idx]).T).unbind(1)
                     if skip is not None else None)
        if const is not None:
            pre_cond = torch.cat([pre_cond[:, :2], pre_cond[:, 2:] + const], dim=1)
    pc = pre_cond.unbind(1)  # per frame, unbound once (indexing in the loop zero-fills full gradients)

    # Frame 1 follows the given first pose: its full normalised input through the pose columns.
    yaw = yaw_of(root_rot)
    cos, sin = torch.cos(yaw), torch.sin(yaw)
    rx, ry, rz = root_pos.unbind(-1)
    tx, ty, tz = gaze_target.unbind(-1)
    gx, gz = rotate_yaw_xz(cos, -sin, tx - rx, tz - rz)
    pose_in0 = (torch.cat([first_pose, torch.stack([gx, ty - ry, gz], -1)], dim=-1) - in_mean) / in_std
    with torch.autocast(device.type, enabled=False):
        pre_first = pose_in0 @ w_pose.T
    state = list(model.generator.initializer(pose_in0, style[:, 0]).to(f32).unbind(0))

    top = StepWeight(w_top)
    lin_a = StepWeight(w_ih0[:, :H].to(step_dtype))
    # Layer k's new state feeds layer k+1's input gates (this frame) and its own gates (next frame).
    stacked = [StepWeight(torch.cat([getattr(gru, f"weight_ih_l{k}"), getattr(gru, f"weight_hh_l{k - 1}")])
                          .to(step_dtype)) for k in range(1, L)]
    stacked_b = [torch.cat([getattr(gru, f"bias_ih_l{k}"), getattr(gru, f"bias_hh_l{k - 1}")]) for k in range(1, L)]
    gh_low = [F.linear(state[k], getattr(gru, f"weight_hh_l{k}"), getattr(gru, f"bias_hh_l{k}")).to(f32)
              for k in range(L - 1)]
    w_gaze_t = w_gaze.T  # (3, 4H)
    rx_seq, ry_seq, rz_seq, yaw_seq, tops = [rx], [ry], [rz], [yaw], []
    H4, H3 = 4 * H, 3 * H
    for i in range(1, frames):
        z_all = top(state[-1]).to(f32) + b_top
        m, gh_top, vel = z_all.split((H4, H3, 4), dim=-1)
        if i == 1:
            pre = pre_first + pc[1]
        else:  # the root of frame i - 1 from its output velocities, then the gaze it sees
            if root_skip is not None:
                vel = vel + root_skip[i - 1]
            dx, dz = rotate_yaw_xz(cos, sin, vel[:, 0] * dt, vel[:, 2] * dt)
            rx, ry, rz, yaw = rx + dx, ry + vel[:, 1] * dt, rz + dz, yaw + vel[:, 3] * dt
            cos, sin = torch.cos(yaw), torch.sin(yaw)
            rx_seq.append(rx), ry_seq.append(ry), rz_seq.append(rz), yaw_seq.append(yaw)
            gx, gz = rotate_yaw_xz(cos, -sin, tx - rx, tz - rz)
            pre = torch.addmm(m + pc[i], torch.stack([gx, ty - ry, gz], -1), w_gaze_t)
        pre_a, gi = pre.split((H, H3), dim=-1)
        gi = lin_a(F.elu(pre_a)).to(f32) + gi
        new = []
        for k in range(L):
            gh = gh_top if k == L - 1 else gh_low[k]
            new.append(_gru_update(gi, gh, state[k], H))
            if k < L - 1:
                gi, gh_low[k] = (stacked[k](new[k]).to(f32) + stacked_b[k]).split(H3, dim=-1)
        state = new
        tops.append(state[-1])

    if tops:
        hs = torch.stack(tops, 1)                                                # (B, T - 1, H)
        out = onednn.linear(hs, dec.out.weight, dec.out.bias).to(f32)
        if skip is not None:
            out = out + style[:, 1:].to(f32) @ skip.T
        poses = torch.cat([first_pose[:, None], out * out_std + out_mean], dim=1)
        vel = (out[:, -1, root_idx]) * out_std[root_idx] + out_mean[root_idx]   # the last frame's root step
        dx, dz = rotate_yaw_xz(cos, sin, vel[:, 0] * dt, vel[:, 2] * dt)
        rx_seq.append(rx + dx), ry_seq.append(ry + vel[:, 1] * dt), rz_seq.append(rz + dz)
        yaw_seq.append(yaw + vel[:, 3] * dt)
    else:
        poses = first_pose[:, None]
    rpos = torch.stack([torch.stack(rx_seq, 1), torch.stack(ry_seq, 1), torch.stack(rz_seq, 1)], -1)
    return {"pose": poses, "root_pos": rpos, "root_rot": quat_from_yaw(torch.stack(yaw_seq, 1))}
