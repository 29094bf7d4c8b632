"""`experiment=paper` restores the authors' generation and evaluation settings (docs/departures.md), and
each of them does what it says on a generated take."""
from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from pipeline.config import compose
from pipeline.generation.generator import Generator, generate_options
from pipeline.motion.features import decode

PAPER_KEYS = {
    "generate.first_pose": "example",
    "generate.blend_in_seconds": 0.0,
    "generate.gaze_target": "first_pose",
    "generate.blend_seconds": 0.0,
    "generate.stage.first_pose": "example",
    "evaluate.require_mean_first_pose": False,
    "features.audio_std": "pooled",
    "model.style.gaze_zero": "raw",
    "model.generator.style_skip": False,
    "data.source": "zeggs",
}
# what the default (synthetic corpus, tiny model) pipeline uses instead
DEFAULT_KEYS = {
    "generate.first_pose": "example",
    "generate.blend_in_seconds": 0.3,
    "generate.gaze_target": "ahead",
    "generate.blend_seconds": 1.0,
    "generate.stage.first_pose": "mean",
    "evaluate.require_mean_first_pose": True,
    "features.audio_std": "per_dim",
    "model.style.gaze_zero": "normalised",
    "model.generator.style_skip": True,
    "data.source": "synthetic",
}


def _select(cfg, key):
    node = cfg
    for part in key.split("."):
        node = node[part]
    return node


@pytest.mark.parametrize("experiment, expected", [(["experiment=paper"], PAPER_KEYS), ([], DEFAULT_KEYS)])
def test_experiment_paper_sets_the_authors_generation(experiment, expected):
    cfg = compose(experiment)
    assert {key: _select(cfg, key) for key in expected} == expected


@pytest.fixture(scope="module")
def paper_gen(ws):
    """The tiny checkpoint with the paper's generate settings."""
    return Generator(None, generate_options([f"checkpoint={ws.checkpoint}"], "paper"))


def test_paper_generation_starts_from_the_example_without_blend_in(paper_gen, gen, ws):
    [res] = paper_gen.generate(ws.talk, str(ws.happy), seed=4, temperature=0)
    ex = paper_gen.example(ws.happy)
    np.testing.assert_allclose(res.pose[0], ex.anim[0, : len(res.pose[0])], rtol=1e-6)
    # no blend-in: the local transforms are the decoded network output as it is
    _, positions = decode(res.pose, paper_gen.skeleton.num_joints, res.root_pos.astype(np.float64),
                          res.root_rot.astype(np.float64), paper_gen.hips)
    np.testing.assert_allclose(res.positions, positions, atol=1e-6)
    [blended] = gen.generate(ws.talk, str(ws.happy), seed=4, temperature=0)
    assert np.abs(blended.positions[1:20] - res.positions[1:20]).max() > 1e-3  # the default fades (0.3 s)


def test_paper_transitions_switch_at_once(paper_gen, ws):
    track = paper_gen.style_track([paper_gen.posterior(str(ws.happy)), paper_gen.posterior(str(ws.sad))], 120,
                                  0.0, 1, transitions=[0, 1.0],
                                  blend_seconds=float(paper_gen.cfg.generate.blend_seconds))
    happy, sad = track[0], track[-1]
    assert not np.allclose(happy, sad)
    np.testing.assert_array_equal(track[:60], np.broadcast_to(happy, (60, len(happy))))  # frames 0-59: the first style
    np.testing.assert_array_equal(track[60:], np.broadcast_to(sad, (60, len(sad))))      # from 1.0 s on: the second


def test_cli_options_take_the_paper_generation(ws):
    from pipeline.commands.generate import options
    from pipeline.errors import UserError

    g = options(["generate=paper", f"checkpoint={ws.checkpoint}", "seed=3"])
    assert (g.blend_in_seconds, g.gaze_target, g.seed) == (0.0, "first_pose", 3)
    assert OmegaConf.to_container(g) == OmegaConf.to_container(compose(["experiment=paper"]).generate) | {
        "checkpoint": str(ws.checkpoint), "seed": 3}
    with pytest.raises(UserError, match="nope"):
        options(["generate=nope"])
