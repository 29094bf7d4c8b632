"""A fast, memory-bounded inference path for ZeroEGGS' autoregressive loop (same maths as `ZeroEGGS.unroll`).

`ZeroEGGS.unroll` is written for training: per frame it concatenates, normalises and projects the
1134-d previous pose. For inference the affine parts fold together once per model:

- the speech and style columns of the input Linear and of the first GRU layer's input projection do
  not depend on the previous pose, so they are computed for a whole chunk of frames in one matmul;
- the previous pose enters only through `normalise(out_std * (W_o h + b_o) + out_mean)`, an affine map
  of the top GRU state h, so the output layer, the de/normalisation and the pose columns of both input
  projections fold into one (4H x H) matrix applied to h; the same matmul also gives the top layer's
  recurrent gates and the 6 root-velocity outputs the character update needs;
- the full 1131-d pose is decoded after each chunk from the stored top states in one matmul.

Per frame that leaves four matrix-vector products and the GRU gate arithmetic. The speech encoder is
run chunk by chunk with as much context as its receptive field needs, so the result is the same as
encoding the whole clip at once while memory stays bounded by the chunk size (plus the output itself).
Weights may be stored in bfloat16 (`dtype`) for speed; the state and the character update stay fp32.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from pipeline.model.zeggs import ZeroEGGS, _safe_std, gaze_in_root_space, integrate_root


def speech_context(model: ZeroEGGS) -> int:
    """Frames of context each side that one output frame of the speech encoder depends on."""
    return int(model.speech_encoder.pad)


@torch.inference_mode()
def encode_speech_range(model: ZeroEGGS, audio: torch.Tensor, start: int, stop: int) -> torch.Tensor:
    """Speech embeddings of frames [start, stop) of raw audio features (B, T, C), exact at chunk edges."""
    ctx = speech_context(model)
    lo, hi = max(0, start - ctx), min(audio.shape[1], stop + ctx)
    # At the clip's own edges the encoder's replicate padding applies, as when encoding the whole clip.
    enc = model.encode_speech(audio[:, lo:hi])
    return enc[:, start - lo: start - lo + (stop - start)]


class FusedDecoder:
    """The folded weights of one ZeroEGGS model and a loop that unrolls them over frames."""

    def __init__(self, model: ZeroEGGS, dtype: torch.dtype = torch.float32, chunk: int = 512) -> None:
        self.model = model
        self.dtype = dtype
        self.chunk = int(chunk)
        lay = model.layout
        dec = model.generator.decoder
        gru = dec.gru
        d = torch.float64  # fold in double precision, store in `dtype`
        H, P, Y = gru.hidden_size, lay.input_dim, lay.output_dim
        self.H, self.layers = H, gru.num_layers
        in_mean = model.anim_input_mean.to(d)
        in_std = _safe_std(model.anim_input_std).to(d)
        out_mean, out_std = model.anim_output_mean.to(d), model.anim_output_std.to(d)
        w_inp, b_inp = dec.inp.weight.to(d), dec.inp.bias.to(d)
        w_ih0, b_ih0 = gru.weight_ih_l0.to(d), gru.bias_ih_l0.to(d)
        w_o, b_o = dec.out.weight.to(d), dec.out.bias.to(d)

        # Columns acting on the normalised previous pose (P) and on the speech/style condition.
        w_pose = torch.cat([w_inp[:, :P], w_ih0[:, H: H + P]])            # (4H, P)
        w_cond = torch.cat([w_inp[:, P:], w_ih0[:, H + P:]])              # (4H, D_c)
        b_cond = torch.cat([b_inp, b_ih0])
        scale = out_std / in_std[:Y]
        w_fold = w_pose[:, :Y] @ (scale[:, None] * w_o)                   # (4H, H)
        b_fold = w_pose[:, :Y] @ ((b_o * out_std + out_mean - in_mean[:Y]) / in_std[:Y])
        w_gaze = w_pose[:, Y:] / in_std[Y:]                               # (4H, 3)
        b_fold = b_fold - w_gaze @ in_mean[Y:]
        w_root = out_std[:6, None] * w_o[:6]                              # root_vel | root_vrt
        b_root = b_o[:6] * out_std[:6] + out_mean[:6]
        top = self.layers - 1
        w_hh_top = getattr(gru, f"weight_hh_l{top}").to(d)
        b_hh_top = getattr(gru, f"bias_hh_l{top}").to(d)

        f32 = torch.float32
        self.w_top = torch.cat([w_fold, w_hh_top, w_root]).to(dtype).contiguous()
        self.b_top = torch.cat([b_fold, b_hh_top, b_root]).to(f32)
        self.w_pose = w_pose.to(f32)   # used once, for the given first pose
        self.w_cond = w_cond.to(dtype)
        self.b_cond = b_cond.to(f32)
        self.w_gaze = w_gaze.to(f32)
        self.w_a = w_ih0[:, :H].to(dtype).contiguous()
        self.w_ih = [None] + [getattr(gru, f"weight_ih_l{k}").to(dtype) for k in range(1, self.layers)]
        self.b_ih = [None] + [getattr(gru, f"bias_ih_l{k}").to(f32) for k in range(1, self.layers)]
        self.w_hh = [getattr(gru, f"weight_hh_l{k}").to(dtype) for k in range(self.layers)]
        self.b_hh = [getattr(gru, f"bias_hh_l{k}").to(f32) for k in range(self.layers)]
        self.w_out = (out_std[:, None] * w_o).to(dtype)
        self.b_out = (b_o * out_std + out_mean).to(f32)
        self.in_mean, self.in_std = in_mean.to(f32), in_std.to(f32)

    def _mv(self, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, K) @ w.T (+ b) in the weights' dtype, result fp32."""
        y = x.to(w.dtype) @ w.T
        y = y.float()
        return y if b is None else y + b

    @staticmethod
    def _cell(gi: torch.Tensor, gh: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        """One GRU cell update from input and recurrent gate pre-activations (PyTorch's r, z, n order)."""
        i_r, i_z, i_n = gi.chunk(3, dim=-1)
        h_r, h_z, h_n = gh.chunk(3, dim=-1)
        r = torch.sigmoid(i_r + h_r)
        z = torch.sigmoid(i_z + h_z)
        n = torch.tanh(i_n + r * h_n)
        return n + z * (h - n)

    @torch.inference_mode()
    def run(self, audio: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor, root_pos: torch.Tensor,
            root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """Unroll like `ZeroEGGS.unroll`, from raw audio features (B, T, C) instead of speech embeddings.

        style (B, D_e) or per frame (B, T, D_e); first_pose raw y (B, Y); root_pos (B, 3); root_rot (B, 4);
        gaze_target (B, 3). Returns raw `pose` (B, T, Y), `root_pos` (B, T, 3), `root_rot` (B, T, 4), fp32.
        """
        model, H = self.model, self.H
        batch, frames, _ = audio.shape
        if style.dim() == 2:
            style = style[:, None, :].expand(batch, frames, style.shape[-1])
        f32 = torch.float32
        first_pose, root_pos, root_rot = first_pose.to(f32), root_pos.to(f32), root_rot.to(f32)
        gaze_target = gaze_target.to(f32)
        Y = first_pose.shape[-1]
        poses = torch.empty(batch, frames, Y)
        rpos_seq = torch.empty(batch, frames, 3)
        rrot_seq = torch.empty(batch, frames, 4)
        poses[:, 0], rpos_seq[:, 0], rrot_seq[:, 0] = first_pose, root_pos, root_rot

        gaze0 = gaze_in_root_space(gaze_target, root_pos, root_rot)
        pose_in0 = (torch.cat([first_pose, gaze0], -1) - self.in_mean) / self.in_std
        state = model.generator.initializer(pose_in0, style[:, 0].to(f32))
        hs = [state[k] for k in range(self.layers)]
        rpos, rrot = root_pos, root_rot
        dt = model.dt
        tops = torch.empty(batch, self.chunk, H)
        for start in range(0, frames, self.chunk):
            stop = min(frames, start + self.chunk)
            speech = encode_speech_range(model, audio, start, stop)
            cond = torch.cat([speech, style[:, start:stop].to(f32)], -1)
            pre_cond = self._mv(cond.reshape(-1, cond.shape[-1]), self.w_cond, self.b_cond).reshape(batch, stop - start, -1)
            for i in range(max(start, 1), stop):
                # The frame before i: its pose enters through the top state (folded), its root through gaze.
                m = self._mv(hs[-1], self.w_top, self.b_top)
                gh_top = m[:, 4 * H: 7 * H]
                if i == 1:
                    pre = pose_in0 @ self.w_pose.T
                else:
                    vel = m[:, 7 * H:]
                    rpos, rrot = integrate_root(rpos, rrot, vel[:, :3], vel[:, 3:6], dt)
                    rpos_seq[:, i - 1], rrot_seq[:, i - 1] = rpos, rrot
                    pre = m[:, : 4 * H] + gaze_in_root_space(gaze_target, rpos, rrot) @ self.w_gaze.T
                pre = pre + pre_cond[:, i - start]
                a = F.elu(pre[:, :H])
                gi = self._mv(a, self.w_a) + pre[:, H:]
                new = []
                for k in range(self.layers):
                    if k > 0:
                        gi = self._mv(new[-1], self.w_ih[k], self.b_ih[k])
                    gh = gh_top if k == self.layers - 1 else self._mv(hs[k], self.w_hh[k], self.b_hh[k])
                    new.append(self._cell(gi, gh, hs[k]))
                hs = new
                tops[:, i - start] = hs[-1]
            lo = max(start, 1)
            if stop > lo:
                flat = tops[:, lo - start: stop - start].reshape(-1, H)
                poses[:, lo:stop] = self._mv(flat, self.w_out, self.b_out).reshape(batch, stop - lo, Y)
        if frames > 1:
            last = poses[:, -1]
            rpos, rrot = integrate_root(rpos, rrot, last[:, :3], last[:, 3:6], dt)
            rpos_seq[:, -1], rrot_seq[:, -1] = rpos, rrot
        return {"pose": poses, "root_pos": rpos_seq, "root_rot": rrot_seq}
