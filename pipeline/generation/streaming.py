"""Real-time streaming generation: audio chunks of any size in, the poses that the audio so far determines out.

Every stage keeps only the state it needs (docs/streaming.md), so a stream of any length runs in constant
memory, and its output equals the offline generator's (`pipeline.generate.Generator`) for the same audio,
style and seed:

1. resampling to the features' rate with soxr's streaming resampler (bit-identical to the offline
   `librosa.resample(res_type="soxr_hq")` of the whole signal);
2. a fixed loudness gain (given, measured on the whole file up front, or on a calibration prefix),
   where the offline path measures the whole file;
3. STFT frames computed as soon as their window is complete (`audio.window_features`, the offline
   transform's frames without its padding; at the clip's edges the offline `audio.stft_frame_features`);
4. motion-rate features interpolated exactly as `audio.resample_frames` does;
5. the speech encoder run with its receptive field (`decoder.encode_speech_range`), frames emitted once
   their right context is in;
6. the decoder stepped frame by frame with `FusedDecoder`'s folded weights (the same arithmetic as
   `FusedDecoder.run`), the style track from `style.transition_schedule`, the blend-in from `blend_in`.
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from pipeline import audio as audio_mod
from pipeline.errors import UserError
from pipeline.generation.blend_in import blend_in
from pipeline.generation.decoder import FusedDecoder, _gru_cell, _root_step, _to_root, encode_speech_range, \
    speech_context
from pipeline.generation.style import transition_schedule
from pipeline.numerics import PCA
from pipeline.model.character import yaw_of
from pipeline.motion.features import decode
from pipeline.motion.torch_rotations import quat_from_yaw


@dataclass
class Frames:
    """Consecutive generated frames [start, start + n) of a stream (same fields as `generate.Result`)."""

    start: int
    pose: np.ndarray       # (n, 15J+6) raw pose state y (before the blend-in)
    root_pos: np.ndarray   # (n, 3) float32
    root_rot: np.ndarray   # (n, 4) float32
    quats: np.ndarray      # (n, J, 4) local joint rotations (BVH order), blend-in applied
    positions: np.ndarray  # (n, J, 3) local joint positions
    style: np.ndarray      # (n, D_e) the style embedding of each frame

    @property
    def n(self) -> int:
        """Number of frames."""
        return len(self.pose)


def as_mono_float(samples: np.ndarray) -> np.ndarray:
    """Audio samples (n,) or (n, channels), int16/int32 PCM or float, as mono float32 (as `audio.read_audio`)."""
    x = np.asarray(samples)
    if np.issubdtype(x.dtype, np.unsignedinteger):
        raise UserError(f"audio chunk of unsigned {x.dtype}: give signed PCM (int16, int32) or float samples")
    if np.issubdtype(x.dtype, np.integer):
        # soundfile's float reading of PCM: the integer divided by 2^(bits - 1)
        x = x.astype(np.float32) / np.float32(2 ** (8 * x.dtype.itemsize - 1))
    x = x.astype(np.float32, copy=False)
    if x.ndim == 2:
        x = np.ascontiguousarray(x.mean(axis=1, dtype=np.float64), dtype=np.float32)
    elif x.ndim != 1:
        raise UserError(f"audio chunk must be (samples,) or (samples, channels), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise UserError("audio chunk holds NaN or infinite samples")
    return x


def loudness_gain(x: np.ndarray, sr: int, lufs: float) -> float:
    """The gain `audio.loudness_normalize` applies to `x`: to `lufs`, or 1 for silence (below the gate)."""
    loudness = audio_mod.measure_loudness(x, sr)
    if not np.isfinite(loudness) or loudness < audio_mod._ABSOLUTE_GATE_LUFS:
        return 1.0
    return float(10.0 ** ((lufs - loudness) / 20.0))


def file_gain(path: str, cfg: Mapping[str, Any]) -> float:
    """The loudness gain the offline generator applies to an audio file (1 when cfg.loudness_lufs is null)."""
    lufs = cfg["loudness_lufs"]
    if lufs is None:
        return 1.0
    sr = int(cfg["sample_rate"])
    return loudness_gain(audio_mod.load_audio(path, sr), sr, float(lufs))


def resampler_delay_s(sr_in: int, sr_out: int) -> float:
    """Worst lag (s) of soxr's HQ streaming resampler between input fed and output released, fed in 10 ms chunks."""
    if sr_in == sr_out:
        return 0.0
    import soxr

    rs = soxr.ResampleStream(sr_in, sr_out, 1, dtype="float64", quality="HQ")
    step = max(1, sr_in // 100)
    fed = out = 0
    worst = 0.0
    for _ in range(200):  # 2 s: past the filter's start-up, into its periodic steady state
        out += len(rs.resample_chunk(np.zeros(step), last=False))
        fed += step
        # the newest output sample is at (out - 1) / sr_out, the newest input at (fed - 1) / sr_in
        worst = max(worst, (fed - 1) / sr_in - (out - 1) / sr_out)
    return worst


class AudioFeatureStream:
    """Speech features (n_mels + energy per motion frame) of audio fed in chunks, equal to `audio.speech_features`
    of the resampled signal with the same gain."""

    def __init__(self, cfg: Mapping[str, Any], fps: float, sample_rate: int, gain: float | None,
                 calibrate_seconds: float | None) -> None:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):  # a plain dict: read every few frames, OmegaConf access is slow
            cfg = OmegaConf.to_container(cfg, resolve=True)
        self.sr = int(cfg["sample_rate"])
        self.hop, self.n_fft = int(cfg["hop_length"]), int(cfg["n_fft"])
        self.cfg, self.fps, self.in_sr = cfg, float(fps), int(sample_rate)
        self.src_fps = self.sr / self.hop
        # an STFT window reaches `half` samples each side of its centre; k hops cover that
        self.half = self.n_fft // 2
        self.k = -(-self.half // self.hop)
        self._resampler = None
        if self.in_sr != self.sr:
            import soxr

            self._resampler = soxr.ResampleStream(self.in_sr, self.sr, 1, dtype="float64", quality="HQ")
        lufs = cfg["loudness_lufs"]
        if gain is None and lufs is None:
            gain = 1.0
        if gain is None and (calibrate_seconds is None or calibrate_seconds <= 0):
            raise UserError("a stream needs a loudness gain or calibrate_seconds > 0 to measure it")
        self.gain = None if gain is None else float(gain)
        self._calib_n = 0 if gain is not None else int(round(float(calibrate_seconds) * self.sr))
        self._pending: list[np.ndarray] = []  # resampled, not yet gained samples (calibration prefix)
        self._pending_n = 0
        self._x = np.zeros(0, np.float32)  # gained samples [x0, n)
        self._x0 = 0
        self.n = 0                          # samples at self.sr so far
        self._stft = np.zeros((0, int(cfg["n_mels"]) + 1))  # STFT frames [s0, j)
        self._s0 = 0
        self.j = 0                          # next STFT frame to compute
        self.i = 0                          # next motion frame to emit
        self.finished = False

    def push(self, samples: np.ndarray, final: bool = False) -> np.ndarray:
        """Feed mono float32 samples at the input rate; returns the features (m, 81) float32 of the next m frames."""
        if self.finished:
            raise UserError("the stream has finished: no more audio can be fed")
        x = np.asarray(samples, np.float32)
        if self._resampler is not None:
            x = self._resampler.resample_chunk(x.astype(np.float64), last=final).astype(np.float32)
        if self.gain is None:
            self._pending.append(x)
            self._pending_n += x.size
            if self._pending_n < self._calib_n and not final:
                return np.zeros((0, self._stft.shape[1]), np.float32)
            x = np.concatenate(self._pending)
            self._pending, self._pending_n = [], 0
            self.gain = loudness_gain(x, self.sr, float(self.cfg["loudness_lufs"]))
        self._append((x.astype(np.float64) * self.gain).astype(np.float32))
        self._stft_frames(final)
        out = self._motion_frames(final)
        self.finished = final
        return out

    def _append(self, x: np.ndarray) -> None:
        self._x = np.concatenate([self._x, x]) if self._x.size else x
        self.n += x.size

    def _stft_frames(self, final: bool) -> None:
        """Compute every STFT frame whose window is complete (all remaining ones when final)."""
        n, hop = self.n, self.hop
        if final:
            if n == 0:
                return
            j_max = (max(n, self.n_fft)) // hop  # offline pads a clip shorter than one window with zeros
        else:
            j_max = (n - self.half) // hop  # frame j needs samples up to hop * j + half
            if hop * j_max + self.half < self.n_fft:  # the first frames need a whole window for their reflection
                return
        if j_max < self.j:
            return
        count = j_max + 1 - self.j
        if self.j >= self.k and not final:  # windows wholly inside the audio: no padding involved
            new = audio_mod.window_features(self._x, hop * self.j - self._x0, count, self.cfg)
        else:  # the clip's own edges: the offline transform with its reflect padding, on the samples near them
            s0 = hop * (self.j - self.k) if self.j >= self.k else 0
            s1 = n if final else hop * j_max + self.half
            feats = audio_mod.stft_frame_features(self._x[s0 - self._x0: s1 - self._x0], self.cfg)
            first = self.j - s0 // hop
            new = feats[first: first + count]
        self._stft = np.concatenate([self._stft, new])
        self.j = j_max + 1
        # keep the samples the next frame's window (and its left context) reads
        keep = hop * (self.j - self.k) if self.j >= self.k else 0
        if keep > self._x0:
            self._x = self._x[keep - self._x0:]
            self._x0 = keep

    def _motion_frames(self, final: bool) -> np.ndarray:
        """Interpolate the motion frames whose STFT neighbours are known (as `audio.resample_frames`)."""
        ratio = self.src_fps / self.fps
        if final:
            stop = audio_mod.n_frames_for(self.n, self.sr, self.fps)
            last = self.j - 1
        else:
            # frame i reads STFT frames floor(i * ratio) and the one after it
            stop = self.i
            while math.floor(stop * ratio) + 1 <= self.j - 1:
                stop += 1
            last = None
        if stop <= self.i:
            return np.zeros((0, self._stft.shape[1]), np.float32)
        pos = np.arange(self.i, stop, dtype=np.float64) * ratio
        if last is not None:
            pos = np.clip(pos, 0.0, last)  # hold the last STFT frame past the end of the audio
        lo = np.floor(pos).astype(np.int64)
        hi = lo + 1 if last is None else np.minimum(lo + 1, last)
        w = (pos - lo)[:, None]
        f = self._stft
        out = ((1.0 - w) * f[lo - self._s0] + w * f[hi - self._s0]).astype(np.float32)
        self.i = stop
        drop = int(math.floor(self.i * ratio)) - self._s0
        if drop > 0:
            self._stft, self._s0 = self._stft[drop:], self._s0 + drop
        return out

    def buffer_sizes(self) -> dict[str, int]:
        """Rows held in each buffer (a bounded-state check)."""
        return {"samples": int(self._x.size), "stft_frames": len(self._stft), "calibration": self._pending_n}


class SpeechEncoderStream:
    """Speech embeddings of motion-rate features fed in order, each emitted once its receptive field is in."""

    def __init__(self, model) -> None:
        self.model = model
        self.ctx = speech_context(model)
        self._f = torch.zeros(0, int(model.audio_input_mean.numel()))  # features [f0, f0 + len)
        self._f0 = 0
        self.e = 0  # next frame to encode

    def push(self, feats: np.ndarray, final: bool) -> torch.Tensor:
        """Append features (m, 81); returns embeddings (k, D_s) of frames [e, e + k)."""
        self._f = torch.cat([self._f, torch.from_numpy(np.asarray(feats, np.float32))])
        known = self._f0 + len(self._f)
        stop = known if final else known - self.ctx
        if stop <= self.e:
            return torch.zeros(0, self.model.speech_encoder.proj.out_features)
        lo = max(0, self.e - self.ctx)
        window = self._f[lo - self._f0: min(known, stop + self.ctx) - self._f0][None]
        emb = encode_speech_range(self.model, window, self.e - lo, stop - lo)[0]
        self.e = stop
        keep = max(0, self.e - self.ctx)
        if keep > self._f0:
            self._f, self._f0 = self._f[keep - self._f0:], keep
        return emb

    def buffer_sizes(self) -> dict[str, int]:
        """Rows held (a bounded-state check)."""
        return {"speech_features": len(self._f)}


class DecoderStream:
    """`FusedDecoder.run` at batch 1, stepped a few frames at a time: the same folded weights and arithmetic.
    (Its caller caps torch's threads, as `FusedDecoder.run` does in its frame loop: `StreamingGenerator._threads`.)"""

    @torch.inference_mode()
    def __init__(self, fused: FusedDecoder, first_pose: np.ndarray, style0: np.ndarray, gaze_distance: float) -> None:
        self.f = fused
        model = fused.model
        f32 = torch.float32
        self.rpos = np.zeros((1, 3))
        root_rot = torch.zeros(1, 4, dtype=torch.float64)
        root_rot[:, 0] = 1.0
        self.yaw = yaw_of(root_rot).numpy().copy()
        self.target = np.array([[0.0, 0.0, float(gaze_distance)]])  # as Generator.run: straight ahead
        self.w_gaze = fused.w_gaze.numpy().T.copy()
        first = torch.as_tensor(np.asarray(first_pose, np.float32))[None]
        gaze0 = torch.from_numpy(_to_root(self.target, self.rpos, self.yaw)).float()
        self.pose_in0 = (torch.cat([first, gaze0], -1) - fused.in_mean) / fused.in_std
        state = model.generator.initializer(self.pose_in0, torch.as_tensor(style0, dtype=f32)[None])
        self.hs = [state[k].contiguous() for k in range(fused.layers)]
        self.gh_next = [fused.hh[k](self.hs[k]) for k in range(fused.layers - 1)]
        self.prev_style = torch.as_tensor(style0, dtype=f32)[None]  # frame i's input sees frame i - 1's skip
        self.i = 1  # next frame to generate (frame 0 is the given first pose)

    @torch.inference_mode()
    def step(self, speech: torch.Tensor, style: torch.Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frames [i, i + n) from their speech embeddings (n, D_s) and styles (n, D_e): raw pose (n, Y) float32,
        root position (n, 3) and yaw (n,) float64."""
        f, H, n = self.f, self.f.H, len(speech)
        H3, H4 = 3 * H, 4 * H
        cond = torch.cat([speech, style], -1)
        pre_cond = f.cond(cond).reshape(1, n, H4).transpose(0, 1).contiguous()
        prev = self.prev_style if n == 1 else torch.cat([self.prev_style, style[:-1]])
        if f.skip:
            add = prev @ f.skip_fold.T
            if self.i == 1:
                add[0] = 0.0  # frame 1 follows the given first pose, not an output
            pre_cond += add[:, None]
            root_skip = (style @ f.skip_root.T).numpy()
        tops = torch.empty(n, 1, H)
        rpos_out, yaw_out = np.empty((n, 3)), np.empty(n)
        top_k = f.layers - 1
        hs, gh_next = self.hs, self.gh_next
        for t in range(n):
            m_fold, gh_top = f.top(hs[-1]).split((H4, H3), dim=1)
            if self.i + t == 1:
                pre = torch.addmm(pre_cond[t], self.pose_in0, f.w_pose.T)
            else:
                gz = torch.from_numpy(_to_root(self.target, self.rpos, self.yaw).astype(np.float32) @ self.w_gaze)
                pre = m_fold + pre_cond[t] + gz
            pre_a, pre_gi = pre.split((H, H3), dim=1)
            gi = f.lin_a(F.elu(pre_a)).add_(pre_gi)
            for k in range(f.layers):
                gh = gh_top if k == top_k else gh_next[k]
                hs[k] = _gru_cell(gi, gh, hs[k], H, tops[t] if k == top_k else None)
                if k < top_k:
                    gi, gh_next[k] = f.stacked[k + 1](hs[k]).split(H3, dim=1)
            # this frame's root, which `FusedDecoder.run` integrates at the start of the next frame
            vel = f.root(hs[-1]).numpy()
            if f.skip:
                vel = vel + root_skip[t]
            self.rpos, self.yaw = _root_step(self.rpos, self.yaw, vel, f.model.dt)
            rpos_out[t], yaw_out[t] = self.rpos[0], self.yaw[0]
        poses = f.out(tops[:, 0])
        if f.skip:
            poses += style @ f.skip_out.T
        self.prev_style = style[-1:].clone()
        self.i += n
        return poses.numpy(), rpos_out, yaw_out


class StyleSchedule:
    """The style of each frame: one embedding, or a sequence of them crossfaded as `style.transition_schedule`
    does, optionally moved along a PCA axis; completed transitions are dropped (bounded state)."""

    def __init__(self, embedding: np.ndarray, blend_frames: int, move: tuple[PCA, int, float] | None = None,
                 offset: np.ndarray | None = None) -> None:
        """`move`: (PCA, component, amount in standard deviations) applied to every row, as `PCA.move`;
        `offset`: the posture offset of a posture_anchor model (crossfaded as the embeddings, never moved)."""
        self.embeddings = [np.asarray(embedding, np.float32)]
        self.offsets = None if offset is None else [np.asarray(offset, np.float32)]
        self.starts = [0]
        self.blend = int(blend_frames)
        self.move = move

    @property
    def dim(self) -> int:
        """Embedding size."""
        return self.embeddings[0].shape[-1]

    def add(self, embedding: np.ndarray, start: int, offset: np.ndarray | None = None) -> None:
        """Crossfade to `embedding` (and `offset`, 0 if None, where the schedule has offsets) centred on frame
        `start` (after every earlier change)."""
        if int(start) <= self.starts[-1]:
            raise UserError(f"a style change must come after the previous one (frame {self.starts[-1]}), got {start}")
        self.embeddings.append(np.asarray(embedding, np.float32))
        if self.offsets is not None:
            self.offsets.append(np.zeros_like(self.offsets[0]) if offset is None else np.asarray(offset, np.float32))
        self.starts.append(int(start))

    def settled(self, k: int) -> int:
        """First frame from which change k is complete (its weight is exactly 1)."""
        return self.starts[k] + (self.blend + 1) // 2

    def _track(self, values: list[np.ndarray], lo: int, hi: int) -> np.ndarray:
        """Rows (hi - lo, .) of `values` (one per change) crossfaded over frames [lo, hi)."""
        base = self.starts[0]
        if len(values) == 1:
            return np.broadcast_to(values[0], (hi - lo, values[0].shape[-1])).astype(np.float32)
        return transition_schedule(np.stack(values), [s - base for s in self.starts], hi - lo, self.blend,
                                   first_frame=lo - base)

    def rows(self, lo: int, hi: int) -> np.ndarray:
        """Styles (hi - lo, D_e) float32 of frames [lo, hi)."""
        done = [k for k in range(len(self.starts)) if self.settled(k) <= lo]
        j = done[-1] if done else 0
        if j:  # the changes before j are complete for every frame from lo on: start from embedding j
            self.embeddings, self.starts = self.embeddings[j:], self.starts[j:]
            if self.offsets is not None:
                self.offsets = self.offsets[j:]
        track = self._track(self.embeddings, lo, hi)
        if self.move is not None:
            pca, component, amount = self.move
            track = pca.move(track, int(component), float(amount))
        return np.asarray(track, np.float32)

    def offset_rows(self, lo: int, hi: int) -> np.ndarray | None:
        """Posture offsets (hi - lo, Y) float32 of frames [lo, hi) (after `rows` for the same frames), or None."""
        return None if self.offsets is None else np.asarray(self._track(self.offsets, lo, hi), np.float32)


class StreamingGenerator:
    """Audio chunks in, poses out, with a stated latency (`lookahead_ms`); see docs/streaming.md."""

    def __init__(self, gen, style: StyleSchedule, first_pose: np.ndarray, sample_rate: int, gain: float | None,
                 calibrate_seconds: float | None, blend_in_seconds: float, rng: np.random.Generator | None,
                 temperature: float) -> None:
        """`gain`: linear loudness gain, or None to measure it on the first `calibrate_seconds`; `rng` and
        `temperature` draw live style changes given as posteriors (rng None: embeddings only)."""
        if gen.model.gesture_latent is not None:
            # frame t's latent interpolates towards the next chunk's, and the offline take holds the last chunk's
            # to the end, which a stream cannot know until it ends
            raise UserError("streaming does not draw a gesture latent (model.gesture_latent): generate offline",
                            gen.checkpoint)
        self.gen, self.style = gen, style
        self.fps = gen.fps
        self.sample_rate = int(sample_rate)
        if self.sample_rate <= 0:
            raise UserError(f"sample rate must be positive, got {sample_rate}")
        self.audio = AudioFeatureStream(gen.cfg.audio, self.fps, self.sample_rate, gain, calibrate_seconds)
        self.speech = SpeechEncoderStream(gen.model)
        self.first_pose = np.asarray(first_pose, np.float32)
        # a posture_anchor model runs on poses less the offset, as `Generator.run` does
        offset0 = style.offset_rows(0, 1)
        self.decoder = DecoderStream(gen.decoder, self.first_pose if offset0 is None else self.first_pose - offset0[0],
                                     style.rows(0, 1)[0], float(gen.cfg.features.gaze_distance))
        self.blend = int(round(float(blend_in_seconds) * self.fps))
        if self.blend < 0:
            raise UserError(f"blend_in_seconds must be 0 or more, got {blend_in_seconds}")
        self._prefix: tuple[np.ndarray, np.ndarray] | None = None  # frames 0.. while the blend-in lasts
        self.rng, self.temperature = rng, float(temperature)
        self.frames_out = 0
        self.samples_in = 0

    # ---------------------------------------------------------------------------------------- latency

    def latency_parts_ms(self) -> dict[str, float]:
        """How the lookahead is made up (ms): STFT half window, STFT hop (interpolation), encoder, resampler."""
        a = self.audio
        return {"stft_half_window": 1e3 * a.half / a.sr, "stft_hop": 1e3 * a.hop / a.sr,
                "speech_encoder": 1e3 * self.speech.ctx / self.fps,
                "resampler": 1e3 * resampler_delay_s(self.sample_rate, a.sr)}

    @property
    def lookahead_ms(self) -> float:
        """Worst delay (ms) from a sample's time to the pose that needs it (for any frame phase); chunking adds
        the chunk length, computation its own time."""
        a = self.audio
        ratio = a.src_fps / self.fps
        worst = 0.0
        for i in range(int(3 * self.fps)):  # the frame/hop phase pattern repeats well within 3 s
            need = a.hop * (math.floor((i + self.speech.ctx) * ratio) + 1) + a.half  # samples frame i reads
            worst = max(worst, need / a.sr - i / self.fps)
        return 1e3 * (worst + resampler_delay_s(self.sample_rate, a.sr))

    # --------------------------------------------------------------------------------------- the style

    def change_style(self, embedding: np.ndarray | Any, at_frame: int | None = None) -> int:
        """Crossfade to a new style (an embedding, or a `style.Posterior` drawn with the stream's rng) centred on
        frame `at_frame` (default: the earliest frame not yet generated whose crossfade can still start on time).
        Returns that frame: offline, `transitions` at frame / fps gives the same poses."""
        earliest = self.decoder.i + self.style.blend // 2
        at = earliest if at_frame is None else int(at_frame)
        if at < earliest:
            raise UserError(f"style change at frame {at} is too late: frames up to {self.decoder.i - 1} are out "
                            f"and the crossfade starts {self.style.blend // 2} frames before its centre")
        offset = None  # an embedding alone has no posture offset (as a .npy embedding offline)
        if hasattr(embedding, "draw"):
            if self.rng is None:
                raise UserError("drawing a style posterior needs the stream's rng (seed)")
            offset = embedding.offset
            embedding = embedding.draw(self.temperature, self.rng)
        emb = np.asarray(embedding, np.float32)
        if emb.shape != (self.style.dim,):
            raise UserError(f"style embedding has shape {emb.shape}, the model needs ({self.style.dim},)")
        self.style.add(emb, at, offset)
        return at

    # ------------------------------------------------------------------------------------------ stream

    def push(self, samples: np.ndarray) -> Frames:
        """Feed an audio chunk (samples,) or (samples, channels), int16 or float; returns the new frames."""
        x = as_mono_float(samples)
        self.samples_in += x.size
        with self._threads():
            return self._advance(self.audio.push(x, final=False), final=False)

    def finish(self) -> Frames:
        """End of the audio: returns the last frames (the right edge of every window is now known)."""
        with self._threads():
            return self._advance(self.audio.push(np.zeros(0, np.float32), final=True), final=True)

    @contextlib.contextmanager
    def _threads(self):
        """Cap torch's threads at generate.loop_threads for a push: a chunk's few frames make every product too
        small to split across threads (on a busy machine the threads' synchronisation costs 20x the work)."""
        threads, cap = torch.get_num_threads(), self.gen.decoder.loop_threads
        if cap is not None:
            torch.set_num_threads(min(threads, int(cap)))
        try:
            yield
        finally:
            torch.set_num_threads(threads)

    def _advance(self, feats: np.ndarray, final: bool) -> Frames:
        emb = self.speech.push(feats, final)
        start = self.frames_out
        stop = self.speech.e
        if final:
            stop = max(stop, 1)
        if stop <= start:
            return self._empty(start)
        parts_pose, parts_rpos, parts_yaw = [], [], []
        if start == 0:  # frame 0: the given first pose at the origin facing +z
            parts_pose.append(self.first_pose[None])
            parts_rpos.append(self.decoder.rpos.copy())
            parts_yaw.append(self.decoder.yaw.copy())
        style = self.style.rows(start, stop)
        lo = max(start, 1)
        if stop > lo:
            pose, rpos, yaw = self.decoder.step(emb[lo - (stop - len(emb)):], torch.from_numpy(style[lo - start:]))
            offset = self.style.offset_rows(start, stop)
            if offset is not None:
                pose = pose + offset[lo - start:]
            parts_pose.append(pose)
            parts_rpos.append(rpos)
            parts_yaw.append(yaw)
        pose = np.concatenate(parts_pose).astype(np.float32)
        root_pos = np.concatenate(parts_rpos).astype(np.float32)
        root_rot = quat_from_yaw(torch.from_numpy(np.concatenate(parts_yaw))).float().numpy()
        gen = self.gen
        quats, positions = decode(pose, gen.skeleton.num_joints, root_pos.astype(np.float64),
                                  root_rot.astype(np.float64), gen.hips)
        quats, positions = self._blend_in(start, quats, positions)
        self.frames_out = stop
        return Frames(start, pose, root_pos, root_rot, quats, positions, style)

    def _blend_in(self, start: int, quats: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`blend_in` on frames [start, ...): it needs frames 0 and 1, kept only while the fade lasts."""
        if self.blend <= 0 or start > self.blend:
            return quats, positions
        if self._prefix is None:
            self._prefix = (quats, positions)
        else:
            self._prefix = (np.concatenate([self._prefix[0], quats]), np.concatenate([self._prefix[1], positions]))
        pq, pp = self._prefix
        if len(pq) < 2:  # frame 1 is not out yet: frame 0 is unchanged by the blend-in
            return quats, positions
        bq, bp = blend_in(pq, pp, self.blend)
        if len(pq) > self.blend + 1:
            self._prefix = (pq[: self.blend + 1], pp[: self.blend + 1])
        return bq[start:], bp[start:]

    def _empty(self, start: int) -> Frames:
        J, Y, D = self.gen.skeleton.num_joints, len(self.first_pose), self.style.dim
        return Frames(start, np.zeros((0, Y), np.float32), np.zeros((0, 3), np.float32), np.zeros((0, 4), np.float32),
                      np.zeros((0, J, 4)), np.zeros((0, J, 3)), np.zeros((0, D), np.float32))

    def buffer_sizes(self) -> dict[str, int]:
        """Size of every buffer the stream holds (rows or samples): constant over a long stream."""
        sizes = {**self.audio.buffer_sizes(), **self.speech.buffer_sizes(), "styles": len(self.style.embeddings)}
        sizes["blend_prefix"] = 0 if self._prefix is None else len(self._prefix[0])
        return sizes


def stream_styles(gen, posteriors: Sequence[Any], temperature: float, seed: int, weights: Sequence[float] | None,
                  transitions: Sequence[float] | None, blend_seconds: float, pca: PCA | None,
                  pca_component: int | None, pca_amount: float) -> tuple[StyleSchedule, np.random.Generator]:
    """The style schedule the offline `Generator.style_track` would build (same draws from Generator(seed)), and
    the rng for later live changes."""
    blend_frames = int(round(float(blend_seconds) * gen.fps))
    if not transitions:
        # constant style: the offline function itself (a per-frame .npy is not a live style)
        if any(p.mu.ndim == 2 for p in posteriors):
            raise UserError("a stream needs one embedding per style, not per-frame embeddings")
        track = gen.style_track(posteriors, 1, temperature, seed, weights, None, blend_seconds, pca, pca_component,
                                pca_amount)
        rng = np.random.default_rng(seed)
        for p in posteriors:  # advance past the draws style_track made, for later changes
            p.draw(temperature, rng)
        return StyleSchedule(track, blend_frames, offset=gen.offset_track(posteriors, 1, weights)), rng
    rng = np.random.default_rng(seed)
    draws = [p.draw(temperature, rng) for p in posteriors]
    if any(d.ndim == 2 for d in draws):
        raise UserError("transitions need one embedding per style, not per-frame embeddings")
    starts = [int(round(float(s) * gen.fps)) for s in transitions]
    if len(starts) != len(draws):
        raise UserError(f"{len(starts)} transition times for {len(draws)} styles")
    if starts[0] != 0:
        raise UserError(f"transition times must start at 0 and increase, got frames {starts}")
    if pca_component is not None and pca is None:
        pca = gen.pca()
    offsets = [None] * len(draws)
    if gen.model.posture_anchor:
        offsets = [gen.offset_track([p], 1) for p in posteriors]
    sched = StyleSchedule(draws[0], blend_frames, None if pca_component is None else (pca, pca_component, pca_amount),
                          offsets[0])
    for d, s, o in zip(draws[1:], starts[1:], offsets[1:]):
        sched.add(d, s, o)
    return sched, rng
