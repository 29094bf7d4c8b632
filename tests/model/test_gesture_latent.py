"""The gesture latent (model.gesture_latent): chunk interpolation and pooling, an untrained latent is the paper's
model, the posterior reaches the decoder and trains, and generation draws z per seed from its own stream."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.config import compose
from pipeline.errors import UserError
from pipeline.model.gesture_latent import GestureLatent, interpolation_matrix, n_chunks
from pipeline.model.training import train
from pipeline.model.zeggs import build_model
from tests.model.model_takes import SMALL, make_features_dir

LATENT = {"dim": 3, "chunk": 8, "hidden": 16}


def test_interpolation_is_linear_between_chunk_centres_and_held_past_the_ends():
    m = interpolation_matrix(frames=37, chunks=5, chunk=8)
    np.testing.assert_allclose(m.sum(1).numpy(), 1.0, atol=1e-6)
    centres = 3.5 + 8 * np.arange(5)  # frame t sits at position (t - 3.5) / 8 in chunk units
    t = np.arange(37)
    want = np.clip((t - 3.5) / 8, 0, 4)
    np.testing.assert_allclose((m.numpy() * np.arange(5)).sum(1), want, atol=1e-6)
    assert m[:4, 0].eq(1).all() and m[36, 4] == 1.0  # before the first centre and past the last: held
    assert centres[1] == 11.5 and m[11, 1] == m[12, 1] == 0.9375
    np.testing.assert_array_equal(interpolation_matrix(5, 1, 8).numpy(), np.ones((5, 1)))


def test_posterior_pools_each_chunk_and_the_partial_last_one_over_its_own_frames():
    torch.manual_seed(0)
    lat = GestureLatent(pose_dim=6, style_dim=4, dim=2, chunk=4, hidden=5)
    pose = torch.randn(2, 10, 6)
    mu, logvar = lat.posterior(pose)
    assert mu.shape == logvar.shape == (2, n_chunks(10, 4), 2) == (2, 3, 2)
    h = torch.nn.functional.elu(lat.frame(pose))
    for k, (lo, hi) in enumerate([(0, 4), (4, 8), (8, 10)]):
        want = lat.head(h[:, lo:hi].mean(1))
        torch.testing.assert_close(torch.cat([mu[:, k], logvar[:, k]], -1), want)
    # a chunk's posterior reads only its own frames
    changed = pose.clone()
    changed[:, 9] += 1.0
    mu2, _ = lat.posterior(changed)
    torch.testing.assert_close(mu2[:, :2], mu[:, :2])
    assert not torch.allclose(mu2[:, 2], mu[:, 2])


def _inputs(model, batch=2, frames=30, seed=1):
    g = torch.Generator().manual_seed(seed)
    y = model.layout.output_dim
    rot = torch.zeros(batch, 4)
    rot[:, 0] = 1
    return dict(audio=torch.randn(batch, frames, 5, generator=g), style_anim=torch.randn(batch, 40, y + 3, generator=g),
                first_pose=torch.randn(batch, y, generator=g), root_pos=torch.zeros(batch, 3), root_rot=rot,
                gaze_target=torch.randn(batch, 3, generator=g)), torch.randn(batch, frames, y, generator=g)


def _pair():
    torch.manual_seed(0)
    plain = build_model(SMALL).eval()
    with_latent = build_model({**SMALL, "gesture_latent": LATENT}).eval()
    missing, unexpected = with_latent.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("gesture_latent.") for k in missing)
    return plain, with_latent


def test_an_untrained_latent_is_the_paper_model_and_a_trained_one_moves_the_motion():
    plain, lat = _pair()
    inputs, target = _inputs(plain)
    with torch.no_grad():
        ref = plain(**inputs, temperature=0.0)
        out = lat(**inputs, temperature=0.0, target_pose=target)
        torch.testing.assert_close(out["pose"], ref["pose"])  # zero projection: z changes nothing
        assert out["latent_mu"].shape == (2, n_chunks(30, 8), 3)
        lat.gesture_latent.proj.weight.normal_()
        moved = lat(**inputs, temperature=0.0, target_pose=target)
        assert (moved["pose"] - ref["pose"]).abs().max() > 1e-3
        # no target and no z: the prior's mean, z = 0, adds nothing whatever the projection
        torch.testing.assert_close(lat(**inputs, temperature=0.0)["pose"], ref["pose"])
        # a given z is the per-frame style input e + P interp(z), through the folded unroll or the plain loop
        z = torch.randn(2, n_chunks(30, 8), 3)
        given = lat(**inputs, temperature=0.0, latent=z)
        style = given["embedding"][:, None] + lat.gesture_latent.frames(z, 30)
        speech = lat.encode_speech(inputs["audio"])
        plain_loop = lat.unroll(speech, style, inputs["first_pose"], inputs["root_pos"], inputs["root_rot"],
                                inputs["gaze_target"])
        torch.testing.assert_close(given["pose"], plain_loop["pose"], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("bad", [{"dim": -1}, {"chunk": 0}, {"hidden": -4}])
def test_a_latent_size_below_one_is_a_user_error_naming_the_key(bad):
    with pytest.raises(UserError, match="model.gesture_latent needs dim, chunk and hidden >= 1"):
        build_model({**SMALL, "gesture_latent": {**LATENT, **bad}})


def test_gradients_reach_the_posterior_once_the_projection_is_nonzero():
    _, lat = _pair()
    lat.train()
    with torch.no_grad():
        lat.gesture_latent.proj.weight.normal_()
    inputs, target = _inputs(lat)
    out = lat(**inputs, target_pose=target)
    (out["pose"].square().mean() + out["latent_mu"].square().mean()).backward()
    for name, p in lat.gesture_latent.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


@pytest.fixture(scope="module")
def features(tmp_path_factory):
    return make_features_dir(tmp_path_factory.mktemp("feat") / "features", frames=200)


def test_training_with_a_latent_learns_and_logs_its_kl(features, tmp_path):
    fast = ["train.window=32", "train.style_min=48", "train.style_max=64", "train.batch_size=4", "train.threads=1",
            "train.progress=false", "train.eval.batches=1", "train.eval.batch_size=4", "train.log_every=2"]
    cfg = compose([f"train.features_dir={features}", *fast, "train.iters=40",
                   "model.gesture_latent={dim: 4, chunk: 8, hidden: 16}", "train.loss.latent_kl=0.5"])
    metrics = train(cfg, "all", tmp_path / "all")
    # the held-out loss is scored with z = 0 (the prior's mean), not the target's posterior
    assert metrics["heldout_loss"] < 0.95 * metrics["heldout_mean_pose_loss"]
    rows = (tmp_path / "all" / "plots" / "loss.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert header[-1] == "latent_kl"
    kls = [float(r.split(",")[-1]) for r in rows[1:]]
    assert all(np.isfinite(kls)) and max(kls) > 0
    ck = torch.load(tmp_path / "all" / "checkpoint.pt", weights_only=True)
    assert ck["model_cfg"]["gesture_latent"]["dim"] == 4
    assert any(k.startswith("gesture_latent.") for k in ck["model"])
