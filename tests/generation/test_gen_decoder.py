"""The fused inference loop computes what ZeroEGGS.unroll computes; chunked speech encoding is exact."""
from __future__ import annotations

import pytest
import torch

from pipeline.generation.decoder import FusedDecoder, encode_speech_range
from pipeline.model.zeggs import build_model

from tests.generation.conftest import TINY


def _model(layers: int, joints: int = 6, style_skip: bool = False):
    torch.manual_seed(layers)
    cfg = {**TINY, "generator": {**TINY["generator"], "layers": layers, "style_skip": style_skip}}
    m = build_model(cfg, n_joints=joints, audio_dim=81).eval()
    with torch.no_grad():  # non-trivial statistics, including constant output dims (std 0)
        if style_skip:
            m.generator.decoder.style_skip.weight.normal_(0.0, 0.3)
        m.anim_input_mean.normal_()
        m.anim_input_std.uniform_(0.5, 2.0)
        m.anim_output_mean.normal_()
        m.anim_output_std.uniform_(0.1, 1.0)
        m.anim_output_std[8:14] = 0.0
    return m


def _inputs(m, batch: int, frames: int, per_frame_style: bool):
    g = torch.Generator().manual_seed(5)
    d = m.style_dim
    style = torch.randn(batch, frames, d, generator=g) if per_frame_style else torch.randn(batch, d, generator=g)
    rot = torch.nn.functional.normalize(torch.tensor([[1.0, 0.0, 0.3, 0.0]]).repeat(batch, 1), dim=-1)
    return (torch.randn(batch, frames, 81, generator=g), style, torch.randn(batch, m.layout.output_dim, generator=g),
            torch.randn(batch, 3, generator=g) * torch.tensor([1.0, 0.0, 1.0]), rot,
            torch.tensor([[0.0, 0.0, 100.0]]).repeat(batch, 1))


@pytest.mark.parametrize("layers,per_frame,chunk,skip", [(1, False, 64, False), (2, True, 37, False),
                                                        (2, False, 1000, False), (1, True, 37, True),
                                                        (2, False, 64, True)])
def test_fused_loop_matches_unroll(layers, per_frame, chunk, skip) -> None:
    m = _model(layers, style_skip=skip)
    audio, style, pose, rpos, rrot, gaze = _inputs(m, 3, 150, per_frame)
    with torch.no_grad():
        ref = m.unroll(m.encode_speech(audio), style, pose, rpos, rrot, gaze)
    out = FusedDecoder(m, chunk=chunk).run(audio, style, pose, rpos, rrot, gaze)
    for key in ("pose", "root_pos", "root_rot"):
        scale = ref[key].abs().max().item()
        assert (out[key] - ref[key]).abs().max().item() <= 1e-5 * max(scale, 1.0), key


@pytest.mark.parametrize("precision", ["bf16", "int8"])
def test_reduced_precision_weights_stay_close(precision) -> None:
    m = _model(2)
    audio, style, pose, rpos, rrot, gaze = _inputs(m, 2, 120, False)
    ref = FusedDecoder(m).run(audio, style, pose, rpos, rrot, gaze)
    low = FusedDecoder(m, precision).run(audio, style, pose, rpos, rrot, gaze)
    err = (low["pose"] - ref["pose"]).abs().max().item()
    assert 0 < err < 0.05 * ref["pose"].abs().max().item()


def test_unknown_precision() -> None:
    with pytest.raises(ValueError):
        FusedDecoder(_model(1), "fp8")


@pytest.mark.parametrize("start,stop", [(0, 20), (7, 93), (80, 120), (0, 120)])
def test_speech_encoding_in_chunks_is_exact(start, stop) -> None:
    m = _model(1)
    audio = torch.randn(2, 120, 81)
    with torch.no_grad():
        whole = m.encode_speech(audio)
    part = encode_speech_range(m, audio, start, stop)
    torch.testing.assert_close(part, whole[:, start:stop], rtol=1e-5, atol=1e-6)


def test_loop_threads_change_nothing_but_speed() -> None:
    m = _model(2)
    audio, style, pose, rpos, rrot, gaze = _inputs(m, 1, 80, False)
    before = torch.get_num_threads()
    a = FusedDecoder(m, chunk=30).run(audio, style, pose, rpos, rrot, gaze)
    b = FusedDecoder(m, chunk=30, loop_threads=1).run(audio, style, pose, rpos, rrot, gaze)
    assert torch.get_num_threads() == before
    torch.testing.assert_close(a["pose"], b["pose"], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("streams,batch", [(2, 5), (3, 3), (4, 2)])
def test_streams_give_the_takes_of_one_batch(streams, batch) -> None:
    m = _model(2, style_skip=True)
    audio, style, pose, rpos, rrot, gaze = _inputs(m, batch, 70, True)
    before = torch.get_num_threads()
    one = FusedDecoder(m, chunk=30, streams=1).run(audio, style, pose, rpos, rrot, gaze)
    split = FusedDecoder(m, chunk=30, streams=streams).run(audio, style, pose, rpos, rrot, gaze)
    assert torch.get_num_threads() == before
    # each take alone, so that a part put back in the wrong place could not pass
    alone = [FusedDecoder(m, chunk=30).run(*(x[b:b + 1] for x in (audio, style, pose, rpos, rrot, gaze)))
             for b in range(batch)]
    for key in ("pose", "root_pos", "root_rot"):
        assert split[key].shape == one[key].shape
        torch.testing.assert_close(split[key], one[key], rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(split[key], torch.cat([a[key] for a in alone]), rtol=1e-5, atol=1e-5)


def test_an_error_in_a_stream_reaches_the_caller() -> None:
    m = _model(1)
    audio, style, pose, rpos, rrot, gaze = _inputs(m, 4, 20, False)
    before = torch.get_num_threads()
    with pytest.raises(RuntimeError):  # a first pose of the wrong width fails inside every stream
        FusedDecoder(m, streams=2).run(audio, style, pose[:, :-1], rpos, rrot, gaze)
    assert torch.get_num_threads() == before


def test_streams_must_be_positive() -> None:
    with pytest.raises(ValueError):
        FusedDecoder(_model(1), streams=0)
