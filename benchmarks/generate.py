"""Generation speed of the paper-size ZeroEGGS (random weights) on the CPU: `python benchmarks/generate.py`.

Batch 1: 600 frames of speech with a 600-frame style example (style and speech encoding included;
audio and BVH feature extraction timed apart), for the training-code loop (`ZeroEGGS.unroll`), the
fused inference loop in fp32, and with bf16 / int8 weights in the per-frame matmuls, each with the
frame loop on all threads or on one (`_loop1thread`: the process still has 2; chunk-wide work uses both).
Batched: 64 clips generated in one batch, with the frame loop on one thread or split into `--threads` streams
(`FusedDecoder(streams=...)`: each thread unrolls its share of the clips). Each clip is the batch-1 workload
(600 frames of speech, its own 600-frame style example, encoded as part of the timing), so that
`frames_per_s_b64` and `ms_per_frame_b1` measure the same work per clip (`style_encoding_s_b64`: the 64
examples' share); `frames_per_s_b64_clip120` is the fastest configuration again with 120-frame clips (the
example's encoding then costs five times more per frame). The bf16 and int8 runs encode the style examples as
`Generator` does at those precisions: in bf16 where the CPU has bf16 dot products
(`style_encoder_bf16_when_reduced`), else in fp32. Prints key=value lines;
`max_abs_err_vs_fp32` is the largest absolute difference of the raw pose output (y, 600 frames) between the
fastest reduced-precision loop and fp32, `rel_err_vs_fp32` the same divided by the fp32 output's standard deviation.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import soundfile as sf
import torch
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pipeline import audio as audio_mod  # noqa: E402
from pipeline.generation.decoder import FusedDecoder  # noqa: E402
from pipeline.generation.style import native_bf16, style_autocast  # noqa: E402
from pipeline.model.zeggs import build_model  # noqa: E402
from pipeline.motion import bvh as bvh_mod  # noqa: E402
from pipeline.motion.bvh_bench import synthetic_bvh  # noqa: E402
from pipeline.motion.features import extract  # noqa: E402


def _timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time (s) over `repeats` calls, and the last result."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main() -> None:
    """Run the benchmark and print key=value lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--batch-frames", type=int, default=600, help="frames per clip in the batched run")
    ap.add_argument("--short-frames", type=int, default=120, help="frames per clip of the short-clip batched figure")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-unroll", action="store_true", help="skip the slow training-code loop")
    args = ap.parse_args()
    if max(args.batch_frames, args.short_frames) > args.frames:  # the batched clips are cut from the speech
        ap.error(f"--batch-frames and --short-frames must be at most --frames ({args.frames})")
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as the generation CLI does
    torch.manual_seed(0)
    frames = args.frames
    cfg = OmegaConf.to_container(OmegaConf.load(ROOT / "conf" / "model" / "zeggs.yaml"))
    acfg = OmegaConf.load(ROOT / "conf" / "audio" / "zeggs.yaml")
    fcfg = OmegaConf.load(ROOT / "conf" / "features" / "default.yaml")

    with tempfile.TemporaryDirectory() as tmp:
        # inputs on disk, as a user would give them
        clip = synthetic_bvh(75, frames, seed=1)
        bvh_path = Path(tmp) / "style.bvh"
        bvh_mod.write_bvh(bvh_path, clip)
        sr = int(acfg.sample_rate)
        t = np.arange(int(frames / 60 * sr)) / sr
        rng = np.random.default_rng(0)
        wav = 0.3 * np.clip(np.sin(2 * np.pi * 3 * t), 0, None) * rng.standard_normal(t.size)
        wav_path = Path(tmp) / "speech.wav"
        sf.write(str(wav_path), wav.astype(np.float32), sr, subtype="PCM_16")

        def bvh_features() -> np.ndarray:
            b = bvh_mod.read_bvh(bvh_path)
            q, p = bvh_mod.bvh_to_local(b)
            # the synthetic skeleton's joints 3 and 5 stand in for Spine2 and Head
            return extract(q, p, b.parents, b.names, 1 / 60, spine_joint=b.names[3], head_joint=b.names[5],
                           gaze_distance=float(fcfg.gaze_distance)).anim.astype(np.float32)

        def audio_features() -> np.ndarray:
            return audio_mod.file_features(wav_path, acfg, fps=60.0, n_frames=frames)

        bvh_features(), audio_features()  # warm-up: imports, filterbank, first-call costs
        t_bvh, style_anim = _timed(bvh_features, args.repeats)
        t_audio, speech = _timed(audio_features, args.repeats)

    model = build_model(cfg, n_joints=75, audio_dim=81).eval()
    n_params = sum(p.numel() for p in model.parameters())
    style_x = torch.from_numpy(style_anim)[None]
    audio_x = torch.from_numpy(speech)[None]
    pose0 = style_x[:, 0, : model.layout.output_dim]
    rpos, rrot = torch.zeros(1, 3), torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    gaze = torch.tensor([[0.0, 0.0, 100.0]])

    def run_unroll():
        with torch.inference_mode():
            mu, _ = model.encode_style(style_x)
            return model.unroll(model.encode_speech(audio_x), mu, pose0, rpos, rrot, gaze)["pose"]

    precisions = ("fp32", "bf16", "int8")
    decoders = {(p, lt, 1): FusedDecoder(model, p, loop_threads=lt) for p in precisions for lt in (None, 1)}
    decoders.update({(p, 1, args.threads): FusedDecoder(model, p, loop_threads=1, streams=args.threads)
                     for p in precisions})

    def run_fused(precision: str, batch: int = 1, n: int = frames, loop_threads: int | None = None, streams: int = 1):
        dec = decoders[(precision, loop_threads, streams)]
        with torch.inference_mode():
            with style_autocast(model, precision):  # as `Generator` encodes its examples at this precision
                mu = model.encode_style(style_x.expand(batch, -1, -1))[0].float()
            return dec.run(audio_x[:, :n].expand(batch, -1, -1), mu, pose0.expand(batch, -1), rpos.expand(batch, -1),
                           rrot.expand(batch, -1), gaze.expand(batch, -1))["pose"]

    print(f"params={n_params}")
    print(f"threads={torch.get_num_threads()}")
    # bf16 and int8 generation encode the style examples in bf16 where the CPU has bf16 dot products
    print(f"style_encoder_bf16_when_reduced={str(native_bf16()).lower()}")
    # the machine is shared: a load above the core count inflates every figure below
    print(f"loadavg_1min_start={os.getloadavg()[0]:.2f}")
    print(f"feature_extraction_ms={1e3 * (t_bvh + t_audio):.1f}")
    print(f"feature_extraction_bvh_ms={1e3 * t_bvh:.1f}")
    print(f"feature_extraction_audio_ms={1e3 * t_audio:.1f}")
    run_fused("fp32", n=32)  # warm-up (allocator, oneDNN kernels)
    t_fp32, ref = _timed(lambda: run_fused("fp32"), args.repeats)
    if not args.skip_unroll:
        t_unroll, base = _timed(run_unroll, max(1, args.repeats - 1))
        print(f"ms_per_frame_b1_unroll_fp32={1e3 * t_unroll / frames:.3f}")
        print(f"max_abs_err_fused_fp32_vs_unroll={(ref - base).abs().max().item():.3g}")
    print(f"ms_per_frame_b1_fp32={1e3 * t_fp32 / frames:.3f}")
    best = ("fp32", None, t_fp32, ref)
    for precision, lt in (("fp32", 1), ("bf16", None), ("bf16", 1), ("int8", None), ("int8", 1)):
        run_fused(precision, n=32, loop_threads=lt)
        t_p, out = _timed(lambda: run_fused(precision, loop_threads=lt), args.repeats)
        tag = precision + ("_loop1thread" if lt else "")
        print(f"ms_per_frame_b1_{tag}={1e3 * t_p / frames:.3f}")
        if precision != "fp32":
            print(f"max_abs_err_{tag}_vs_fp32={(out - ref).abs().max().item():.3g}")
        if t_p < best[2] and precision != "fp32":
            best = (precision, lt, t_p, out)
    err = (best[3] - ref).abs().max().item()
    print(f"config_b1={best[0]}" + (f"_loop{best[1]}thread" if best[1] else ""))
    print(f"ms_per_frame_b1={1e3 * best[2] / frames:.3f}")
    print(f"ms_per_frame_b1_with_features={1e3 * (best[2] + t_bvh + t_audio) / frames:.3f}")
    print(f"max_abs_err_vs_fp32={err:.3g}")
    print(f"rel_err_vs_fp32={err / ref.std().item():.3g}")
    print(f"fp32_output_std={ref.std().item():.3g}")

    n, batch = args.batch_frames, args.batch
    rates, tags = {}, {}
    configs = [("int8", None, 1), ("int8", 1, 1), ("bf16", 1, 1), ("fp32", 1, 1)]
    if args.threads > 1:
        configs += [(p, 1, args.threads) for p in ("int8", "bf16", "fp32")]
    for precision, lt, streams in configs:
        run_fused(precision, batch=batch, n=8, loop_threads=lt, streams=streams)
        t_b, _ = _timed(lambda: run_fused(precision, batch=batch, n=n, loop_threads=lt, streams=streams), 1)
        tag = precision + ("_loop1thread" if lt else "") + (f"_streams{streams}" if streams > 1 else "")
        rates[tag], tags[tag] = batch * n / t_b, (precision, lt, streams)
        print(f"frames_per_s_b{batch}_{tag}={rates[tag]:.0f}")
    best = max(rates, key=rates.get)
    print(f"config_b64={best}")
    print(f"frames_per_s_b64={rates[best]:.0f}")
    precision, lt, streams = tags[best]
    with torch.inference_mode(), style_autocast(model, precision):
        t_style, _ = _timed(lambda: model.encode_style(style_x.expand(batch, -1, -1)), args.repeats)
    print(f"style_encoding_s_b64={t_style:.3f}")  # part of every batched figure: 64 examples of --frames frames
    t_short, _ = _timed(lambda: run_fused(precision, batch=batch, n=args.short_frames, loop_threads=lt,
                                          streams=streams), args.repeats)
    print(f"frames_per_s_b64_clip{args.short_frames}={batch * args.short_frames / t_short:.0f}")
    print(f"loadavg_1min_end={os.getloadavg()[0]:.2f}")
    onnxruntime_figure(model, audio_x, style_x, pose0, args.repeats, args.threads)


def onnxruntime_figure(model, audio_x: torch.Tensor, style_x: torch.Tensor, pose0: torch.Tensor, repeats: int,
                       threads: int) -> None:
    """`ms_per_frame_b1_onnxruntime`: the graphs of `pipeline.commands.export_onnx` run by onnxruntime at batch 1
    (speech and style encoding included, as in the fused timings), one decoder step per frame."""
    try:
        import onnxruntime as ort

        from pipeline.commands.export_onnx import export_graphs
    except ImportError:
        print("ms_per_frame_b1_onnxruntime=nan")  # the onnx extra is not installed
        return
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    with tempfile.TemporaryDirectory() as tmp:
        paths = export_graphs(model, Path(tmp), 18)
        sess = {k: ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"]) for k, p in paths.items()}
    audio, style, first = audio_x.numpy(), style_x.numpy(), pose0.numpy()
    rpos, yaw, gaze = np.zeros((1, 3), np.float32), np.zeros(1, np.float32), np.array([[0, 0, 100.0]], np.float32)

    def run() -> np.ndarray:
        speech = sess["speech_encoder"].run(None, {"audio_features": audio})[0]
        mu = sess["style_encoder"].run(None, {"style_anim": style})[0]
        state = sess["decoder_init"].run(None, {"first_pose": first, "root_pos": rpos, "yaw": yaw,
                                                "gaze_target": gaze, "style": mu})[0]
        pose, pos, y = first, rpos, yaw
        step = sess["decoder_step"]
        for t in range(1, speech.shape[1]):
            pose, pos, y, state = step.run(None, {"pose": pose, "root_pos": pos, "yaw": y, "gaze_target": gaze,
                                                  "speech": speech[:, t], "style": mu, "state": state})
        return pose

    run()  # warm-up
    t_ort, _ = _timed(run, repeats)
    print(f"ms_per_frame_b1_onnxruntime={1e3 * t_ort / audio.shape[1]:.3f}")


if __name__ == "__main__":
    main()
