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

Per frame that leaves three matrix-vector products (for two GRU layers) and the GRU gate arithmetic; the (yaw-only)
character update runs in numpy on a few numbers per take. The speech encoder is
run chunk by chunk with as much context as its receptive field needs, so the result is the same as
encoding the whole clip at once while memory stays bounded by the chunk size (plus the output itself).
Weights may be stored in bfloat16 or int8 (`precision`) for speed; the state, the gate arithmetic and the
character update stay fp32. int8 uses per-output-channel weight scales and per-call dynamic activation
quantisation (fbgemm's dynamic linear), which on CPUs with VNNI is several times faster at batch 1.

A batch of takes may run as `streams` parts side by side, one thread each: the per-frame products of a few
dozen rows are too small to split across cores inside each product (the synchronisation per product costs
more than it saves), but the takes of a batch are independent, so each core can unroll its own share.
"""
from __future__ import annotations

import threading
import warnings

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.model import onednn
from pipeline.model.character import safe_std, yaw_of
from pipeline.model.zeggs import ZeroEGGS
from pipeline.motion.torch_rotations import quat_from_yaw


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


PRECISIONS = ("fp32", "bf16", "int8")


def _int8_reduce_range() -> bool:
    """Whether int8 activations must keep to 7 bits: fbgemm without VNNI multiplies u8 x s8 pairs with AVX2's
    vpmaddubsw, whose int16 pair sums saturate at full range (0.166 against 0.007 worst pose error on a test
    decoder, AVX2 EPYC); with AVX-512 VNNI the products accumulate in int32 and 8 bits are safe."""
    is_vnni = getattr(torch.cpu, "_is_vnni_supported", None)
    return not (is_vnni is not None and is_vnni())


_REDUCE_RANGE = _int8_reduce_range()


class _Linear:
    """y = x W^T + b with W stored in fp32, bf16 or int8 (per-channel scales, fbgemm dynamic linear)."""

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor | None, precision: str) -> None:
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
        self.precision = precision
        bias = torch.zeros(weight.shape[0], dtype=torch.float64) if bias is None else bias
        self.bias = bias.to(torch.float32).contiguous()
        if precision == "int8":
            w = weight.to(torch.float32)
            scales = (w.abs().amax(dim=1) / 127.0).clamp_min(1e-12).to(torch.float64)
            with warnings.catch_warnings():  # quantized tensors are deprecated in favour of torchao (not installed)
                warnings.simplefilter("ignore")
                qw = torch.quantize_per_channel(w, scales, torch.zeros(len(w), dtype=torch.long), 0, torch.qint8)
                self.packed = torch.ops.quantized.linear_prepack(qw, self.bias)
        else:
            self.weight = weight.to(torch.float32 if precision == "fp32" else torch.bfloat16).contiguous()

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Apply to (N, K) fp32 input; fp32 output."""
        if self.precision == "int8":
            return torch.ops.quantized.linear_dynamic(x.contiguous(), self.packed, _REDUCE_RANGE)
        if self.precision == "fp32":
            return onednn.product(x, self.weight, self.bias)
        return F.linear(x.to(torch.bfloat16), self.weight).float() + self.bias


class FusedDecoder:
    """The folded weights of one ZeroEGGS model and a loop that unrolls them over frames."""

    def __init__(self, model: ZeroEGGS, precision: str = "fp32", chunk: int = 512,
                 loop_threads: int | None = None, streams: int | None = 1) -> None:
        if streams is not None and int(streams) < 1:
            raise ValueError(f"streams must be at least 1 (or None: torch's thread count), got {streams}")
        self.model = model
        self.precision = precision
        # Batches of two or more takes: this many threads, each unrolling its share of the takes on one core
        # (None: as many as torch's threads when `run` is called).
        self.streams = None if streams is None else int(streams)
        # At batch 1 the per-frame matrix-vector products are too small to split across threads: the
        # synchronisation costs more than it saves, badly so on a busy machine. `loop_threads` caps the
        # threads inside the frame loop only; the chunk-wide matmuls keep torch's setting.
        self.loop_threads = loop_threads
        self.chunk = int(chunk)
        lay = model.layout
        dec = model.generator.decoder
        gru = dec.gru
        d = torch.float64  # fold in double precision, then store at `precision`
        H, P, Y = gru.hidden_size, lay.input_dim, lay.output_dim
        self.H, self.layers = H, gru.num_layers
        in_mean = model.anim_input_mean.to(d)
        in_std = safe_std(model.anim_input_std).to(d)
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

        f32, p = torch.float32, precision
        self.top = _Linear(torch.cat([w_fold, w_hh_top]), torch.cat([b_fold, b_hh_top]), p)
        # the root velocities are integrated over the whole take: kept in fp32 so that no drift builds up
        self.root = _Linear(w_root, b_root, "fp32")
        # chunk-wide matmuls (compute bound, a small share of the time) stay fp32 for accuracy
        self.cond = _Linear(w_cond, b_cond, "fp32")
        self.w_pose = w_pose.to(f32)   # used once, for the given first pose
        self.w_gaze = w_gaze.to(f32)
        self.lin_a = _Linear(w_ih0[:, :H], None, p)
        # Layer k's new state feeds both layer k+1's input gates (this frame) and its own recurrent
        # gates (next frame): one matmul with the two weight matrices stacked.
        gw = {name: getattr(gru, name).to(d) for name, _ in gru.named_parameters()}
        self.hh = [_Linear(gw[f"weight_hh_l{k}"], gw[f"bias_hh_l{k}"], "fp32") for k in range(self.layers)]
        self.stacked = [None] + [_Linear(torch.cat([gw[f"weight_ih_l{k}"], gw[f"weight_hh_l{k - 1}"]]),
                                         torch.cat([gw[f"bias_ih_l{k}"], gw[f"bias_hh_l{k - 1}"]]), p)
                                 for k in range(1, self.layers)]
        self.out = _Linear(out_std[:, None] * w_o, b_o * out_std + out_mean, "fp32")
        self.in_mean, self.in_std = in_mean.to(f32), in_std.to(f32)
        # The optional style skip adds W_s e_t to frame t's normalised output: a per-frame term in the folded
        # pose input of frame t + 1, in the root velocities and in the decoded pose.
        self.skip = dec.style_skip is not None
        if self.skip:
            w_s = dec.style_skip.weight.to(d)
            self.skip_fold = (w_pose[:, :Y] @ (scale[:, None] * w_s)).to(f32)  # (4H, D_e) into the next input
            self.skip_root = (out_std[:6, None] * w_s[:6]).to(f32)             # (6, D_e) raw root velocities
            self.skip_out = (out_std[:, None] * w_s).to(f32)                   # (Y, D_e) raw pose

    def run(self, audio: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor, root_pos: torch.Tensor,
            root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """Unroll like `ZeroEGGS.unroll`, from raw audio features (B, T, C) instead of speech embeddings.

        style (B, D_e) or per frame (B, T, D_e); first_pose raw y (B, Y); root_pos (B, 3); root_rot (B, 4);
        gaze_target (B, 3). Returns raw `pose` (B, T, Y), `root_pos` (B, T, 3), `root_rot` (B, T, 4), fp32.
        """
        inputs = (audio, style, first_pose, root_pos, root_rot, gaze_target)
        n = min(torch.get_num_threads() if self.streams is None else self.streams, audio.shape[0])
        if n <= 1:
            return self._run(*inputs)
        return self._run_streams(n, inputs)

    def _run_streams(self, n: int, inputs: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        """`_run` on n parts of the batch at once, one thread each; the parts' outputs concatenated in order."""
        parts = list(zip(*(x.tensor_split(n) for x in inputs)))
        results: list[dict[str, torch.Tensor] | None] = [None] * n
        errors: list[BaseException] = []

        def work(k: int) -> None:
            try:
                torch.set_num_threads(1)  # the thread's own OpenMP setting: its ops run on this thread alone
                results[k] = self._run(*parts[k])
            except BaseException as err:  # re-raised in the calling thread
                errors.append(err)

        threads = torch.get_num_threads()
        # One thread per part; torch's process-wide setting stays at 1 until all are done, so that no part's
        # products start a pool of their own.
        torch.set_num_threads(1)
        try:
            workers = [threading.Thread(target=work, args=(k,), name=f"decoder-stream-{k}") for k in range(1, n)]
            for w in workers:
                w.start()
            work(0)
            for w in workers:
                w.join()
        finally:
            torch.set_num_threads(threads)
        if errors:
            raise errors[0]
        return {key: torch.cat([r[key] for r in results], 0) for key in results[0]}

    @torch.inference_mode()
    def _run(self, audio: torch.Tensor, style: torch.Tensor, first_pose: torch.Tensor, root_pos: torch.Tensor,
             root_rot: torch.Tensor, gaze_target: torch.Tensor) -> dict[str, torch.Tensor]:
        """`run` on one thread of control (inference mode is per thread, so each stream enters it)."""
        model, H = self.model, self.H
        batch, frames, _ = audio.shape
        if style.dim() == 2:
            style = style[:, None, :].expand(batch, frames, style.shape[-1])
        f32 = torch.float32
        first_pose = first_pose.to(f32)
        Y = first_pose.shape[-1]
        poses = torch.empty(batch, frames, Y)
        poses[:, 0] = first_pose
        # The character update runs in numpy float64 on (B, 3)/(B, 4) arrays: a few microseconds per
        # frame where the same dozens of tiny torch ops would cost more than the matmuls at batch 1.
        rpos_seq = np.empty((frames, batch, 3))
        yaw_seq = np.empty((frames, batch))
        rpos = root_pos.double().numpy().copy()
        yaw = yaw_of(root_rot.double()).numpy().copy()
        target = gaze_target.double().numpy()
        rpos_seq[0], yaw_seq[0] = rpos, yaw
        w_gaze = self.w_gaze.numpy().T.copy()  # (3, 4H) float32

        gaze0 = torch.from_numpy(_to_root(target, rpos, yaw)).float()
        pose_in0 = (torch.cat([first_pose, gaze0], -1) - self.in_mean) / self.in_std
        state = model.generator.initializer(pose_in0, style[:, 0].to(f32))
        hs = [state[k].contiguous() for k in range(self.layers)]
        gh_next = [self.hh[k](hs[k]) for k in range(self.layers - 1)]  # recurrent gates of the lower layers
        dt = model.dt
        tops = torch.empty(self.chunk, batch, H)  # frame-major, so each frame's state is contiguous
        H3, H4 = 3 * H, 4 * H
        for start in range(0, frames, self.chunk):
            stop = min(frames, start + self.chunk)
            speech = encode_speech_range(model, audio, start, stop)
            # frame-major before the product: the (B x chunk, 4H) result needs no transposing copy
            cond = torch.cat([speech, style[:, start:stop].to(f32)], -1).transpose(0, 1)
            pre_cond = self.cond(cond.reshape(-1, cond.shape[-1])).reshape(stop - start, batch, H4)  # (chunk, B, 4H)
            if self.skip:  # frame i's input sees the skip of frame i - 1's output
                prev = style[:, torch.clamp(torch.arange(start, stop) - 1, min=0)].to(f32).transpose(0, 1)
                add = prev @ self.skip_fold.T
                if start <= 1 < stop:
                    add[1 - start] = 0.0  # frame 1 follows the given first pose, not an output
                pre_cond += add
                root_skip = (prev @ self.skip_root.T).numpy()
            threads = torch.get_num_threads()
            if self.loop_threads is not None:
                torch.set_num_threads(min(threads, int(self.loop_threads)))
            for i in range(max(start, 1), stop):
                # The frame before i: its pose enters through the top state (folded), its root through gaze.
                m_fold, gh_top = self.top(hs[-1]).split((H4, H3), dim=1)
                if i == 1:
                    pre = torch.addmm(pre_cond[i - start], pose_in0, self.w_pose.T)
                else:
                    vel = self.root(hs[-1]).numpy()  # numpy views and float32 products: no torch conversion ops
                    if self.skip:
                        vel = vel + root_skip[i - start]
                    rpos, yaw = _root_step(rpos, yaw, vel, dt)
                    rpos_seq[i - 1], yaw_seq[i - 1] = rpos, yaw
                    gz = torch.from_numpy(_to_root(target, rpos, yaw).astype(np.float32) @ w_gaze)
                    pre = m_fold + pre_cond[i - start] + gz
                pre_a, pre_gi = pre.split((H, H3), dim=1)
                gi = self.lin_a(F.elu(pre_a)).add_(pre_gi)
                top_k = self.layers - 1
                for k in range(self.layers):
                    gh = gh_top if k == top_k else gh_next[k]
                    hs[k] = _gru_cell(gi, gh, hs[k], H, tops[i - start] if k == top_k else None)
                    if k < top_k:
                        gi, gh_next[k] = self.stacked[k + 1](hs[k]).split(H3, dim=1)
            torch.set_num_threads(threads)
            lo = max(start, 1)
            if stop > lo:
                flat = tops[lo - start: stop - start].reshape(-1, H)  # frame-major, as the loop wrote it
                poses[:, lo:stop] = self.out(flat).reshape(stop - lo, batch, Y).transpose(0, 1)
                if self.skip:
                    poses[:, lo:stop] += style[:, lo:stop].to(f32) @ self.skip_out.T
        if frames > 1:
            last = poses[:, -1].double().numpy()
            rpos, yaw = _root_step(rpos, yaw, last[:, :6], dt)
            rpos_seq[-1], yaw_seq[-1] = rpos, yaw
        return {"pose": poses, "root_pos": torch.from_numpy(rpos_seq.transpose(1, 0, 2)).float(),
                "root_rot": quat_from_yaw(torch.from_numpy(yaw_seq.T)).float()}


def _gru_cell(gi: torch.Tensor, gh: torch.Tensor, h: torch.Tensor, H: int, out: torch.Tensor | None) -> torch.Tensor:
    """GRU update from input and recurrent gate pre-activations (PyTorch's r, z, n order), in few ops."""
    i_rz, i_n = gi.split((2 * H, H), dim=1)
    h_rz, h_n = gh.split((2 * H, H), dim=1)
    r, z = torch.sigmoid(i_rz + h_rz).chunk(2, dim=1)
    n = torch.tanh(torch.addcmul(i_n, r, h_n))
    # h' = (1 - z) n + z h = lerp(n, h, z)
    return torch.lerp(n, h, z) if out is None else torch.lerp(n, h, z, out=out)


def _rotate_yaw(cos: np.ndarray, sin: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (B, 3) vectors about +y by angles given by their cosines and sines (B,)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.stack([cos * x + sin * z, y, cos * z - sin * x], axis=1)


def _to_root(target: np.ndarray, rpos: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World points (B, 3) in the yaw-only root frames (as `zeggs.gaze_in_root_space`)."""
    return _rotate_yaw(np.cos(yaw), -np.sin(yaw), target - rpos)


def _root_step(rpos: np.ndarray, yaw: np.ndarray, vel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """`character.advance_root` in float64 numpy: vel (B, 6) = root_vel | root_vrt, in the previous root's space."""
    new_pos = rpos + _rotate_yaw(np.cos(yaw), np.sin(yaw), vel[:, :3] * dt)
    return new_pos, yaw + vel[:, 4] * dt
