"""Style control: blending, transitions, PCA directions, the label table, frame ranges and errors."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import UserError
from pipeline.generation.style import Posterior, blend, load_labels, parse_frames, transition_schedule


def test_blend_is_the_normalised_weighted_mean() -> None:
    e = np.array([[1.0, 0.0], [0.0, 2.0], [4.0, 4.0]])
    np.testing.assert_allclose(blend(e, [1, 1, 2]), (e[0] + e[1] + 2 * e[2]) / 4, rtol=1e-6)
    np.testing.assert_allclose(blend(e, [0, 3, 0]), e[1])
    np.testing.assert_allclose(blend(e), e.mean(axis=0), rtol=1e-6)
    with pytest.raises(UserError):
        blend(e, [1, 1])
    with pytest.raises(UserError):
        blend(e, [0, 0, 0])


def test_transition_is_smooth_and_reaches_each_style() -> None:
    e = np.array([[0.0, 0.0], [1.0, -2.0], [3.0, 1.0]])
    track = transition_schedule(e, [0, 100, 200], 300, 40)
    assert track.shape == (300, 2)
    np.testing.assert_allclose(track[:80], np.broadcast_to(e[0], (80, 2)))
    np.testing.assert_allclose(track[121:180], np.broadcast_to(e[1], (59, 2)), atol=1e-6)
    np.testing.assert_allclose(track[221:], np.broadcast_to(e[2], (79, 2)), atol=1e-6)
    np.testing.assert_allclose(track[100], (e[0] + e[1]) / 2, atol=1e-6)  # halfway at the transition time
    # no hard switch: the largest per-frame change is 1.5 / 40 of the jump (smoothstep's peak slope)
    steps = np.abs(np.diff(track, axis=0))
    jump = np.abs(np.diff(e, axis=0)).max()
    assert steps.max() <= 1.5 * jump / 40 + 1e-6
    hard = transition_schedule(e, [0, 100, 200], 300, 0)
    np.testing.assert_allclose(hard[99], e[0])
    np.testing.assert_allclose(hard[100], e[1])
    with pytest.raises(UserError):
        transition_schedule(e, [0, 200, 100], 300, 10)
    with pytest.raises(UserError):
        transition_schedule(e, [5, 100, 200], 300, 10)



def test_posterior_draw_temperature() -> None:
    p = Posterior(np.array([1.0, -1.0]), np.log(np.array([4.0, 0.25])), "x")
    np.testing.assert_allclose(p.draw(0.0, np.random.default_rng(1)), p.mu)
    eps = np.random.default_rng(1).standard_normal(2)
    np.testing.assert_allclose(p.draw(0.5, np.random.default_rng(1)), p.mu + 0.5 * np.array([2.0, 0.5]) * eps,
                               rtol=1e-6)
    fixed = Posterior(np.array([3.0, 3.0]), None, "npy")
    np.testing.assert_allclose(fixed.draw(1.0, np.random.default_rng(2)), [3.0, 3.0])


@pytest.mark.parametrize("text,expected", [("250 850", (250, 850)), ([10, 20], (10, 20)), ("3:9", (3, 9)),
                                           (None, None), ("", None), (float("nan"), None)])
def test_parse_frames(text, expected) -> None:
    assert parse_frames(text) == expected


@pytest.mark.parametrize("bad", ["12", "a b", "9 3", "-1 5"])
def test_parse_frames_rejects(bad) -> None:
    with pytest.raises(UserError):
        parse_frames(bad)


def test_label_table_means_each_styles_windows(ws) -> None:
    table = load_labels(ws.labels)
    assert table.labels == sorted(set(ws.clips["style"]))
    for k, name in enumerate(table.labels):
        np.testing.assert_allclose(table.mu[k], table.bank_mu[table.bank_label == name].mean(axis=0), rtol=1e-6)
    # 300-frame clips in 150-frame windows: two windows per clip
    assert len(table.bank_mu) == 2 * len(ws.clips)
    with pytest.raises(UserError, match="unknown style label 'Nope'.*Happy"):
        table.posterior("Nope")


def test_labels_cli_builds_the_table_beside_the_checkpoint(ws, tmp_path) -> None:
    import shutil

    from pipeline.stages.labels import main

    feats = tmp_path / "processed" / "features"
    feats.mkdir(parents=True)
    np.save(feats / "anim.npy", ws.anim)
    clips = ws.clips.copy()
    clips.loc[clips["style"] == "Sad", "split"] = "heldout"  # held-out clips are not used
    clips.to_csv(feats / "clips.csv", index=False)
    (tmp_path / "models" / "all").mkdir(parents=True)
    shutil.copy(ws.checkpoint, tmp_path / "models" / "all" / "checkpoint.pt")
    main(["variant=all", f"paths.processed={tmp_path / 'processed'}", f"paths.models={tmp_path / 'models'}",
          "generate.label_window=100"])
    table = load_labels(tmp_path / "models" / "all" / "style_labels.npz")
    assert table.labels == ["Happy", "Speech"]
    assert len(table.bank_mu) == 3 * 4  # four train clips of 300 frames, three 100-frame windows each
    with pytest.raises(SystemExit):
        main(["variant=all", f"paths.processed={tmp_path / 'nowhere'}", f"paths.models={tmp_path / 'models'}"])
