"""The `evaluate` stage on a tiny corpus built here: every metric key, valid JSON, PNG figures, previews, and
the rules behind style following and the unseen style."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import soundfile as sf
import torch
from omegaconf import OmegaConf

from pipeline.evaluation import suite as E
from pipeline.audio import speech_features
from pipeline.config import compose
from pipeline.data.zeggs_skeleton import zeggs_skeleton
from pipeline.errors import UserError
from pipeline.evaluation import data as D
from pipeline.evaluation import figures as F
from pipeline.evaluation import style_following as SF
from pipeline.motion import rotations as rot
from pipeline.motion.bvh import bvh_to_local, local_to_bvh, read_bvh, write_bvh
from pipeline.motion.features import extract

LJSPEECH = Path(__file__).resolve().parents[2] / "pipeline" / "assets" / "ljspeech"
FPS = 60.0
SR = 16000
SECONDS = 3.0
PERIOD = 0.5  # beat period (s)
# Arm angle below the T-pose (deg; larger = lower hands) and hip sway (cm) per style; Speech has raised hands.
STYLES = {"Happy": (40.0, 3.0), "Neutral": (62.0, 1.0), "Sad": (75.0, 0.5), "Speech": (-20.0, 2.0)}
TAKES = 3  # per style; the last is held out
COMMON = ["n_clips", "n_gt_clips", "fd_raw", "fd_kinetic", "hellinger_speed", "hellinger_accel", "beat_align",
          "beat_align_mismatched_gt", "jerk", "foot_sliding", "diversity"]
WITH_GT = ["fd_raw", "fd_kinetic", "hellinger_speed", "hellinger_accel", "beat_align", "jerk", "foot_sliding",
           "diversity"]
HELDOUT = ["style_corr_hand_height", "style_corr_sway", "style_corr_hand_radius", "style_corr_hand_spread",
           "style_corr_hand_height_gt", "style_corr_sway_gt"]
UNSEEN = ["oration_recognized", "oration_hand_height", "oration_gt_hand_height",
          "highest_training_style_hand_height"]


# ---------------------------------------------------------------------------------------- a tiny corpus

def take_motion(skel: Any, arm: float, sway: float, phase: float, rng: np.random.Generator) -> tuple[np.ndarray,
                                                                                                      np.ndarray]:
    """Local quats/positions: arms held at `arm` deg with a stroke whose speed minima fall on the beats."""
    names = list(skel.names)
    n = int(SECONDS * FPS)
    t = np.arange(n) / FPS
    quats = np.zeros((n, len(names), 4))
    quats[..., 0] = 1.0
    stroke = 12.0 * np.cos(np.pi * (t - phase) / PERIOD) + rng.normal(0, 0.05, n).cumsum() * 0.1
    for side, sign in (("Right", 1.0), ("Left", -1.0)):
        z = sign * (arm + stroke)
        quats[:, names.index(f"{side}Arm")] = rot.quat_from_euler(np.stack([z, 0 * z, 0 * z], -1), "ZYX")
    for j in ("Spine", "Spine1", "Spine2"):
        quats[:, names.index(j)] = rot.quat_from_euler(
            np.stack([0 * t, 0 * t, 1.5 + 0.3 * np.sin(2 * np.pi * t / 1.7 + phase)], -1), "ZYX")
    positions = np.broadcast_to(skel.offsets, (n, len(names), 3)).copy()
    positions[:, 0] = [0.0, 100.0, 0.0]
    positions[:, 0, 0] += sway * np.sin(2 * np.pi * t / 1.5 + 3 * phase)
    return quats, positions


def beat_wave(phase: float) -> np.ndarray:
    """Clicks (20 ms tone bursts) on the beats, at 16 kHz."""
    x = np.zeros(int(SECONDS * SR), dtype=np.float32)
    burst = np.sin(2 * np.pi * 1000 * np.arange(int(0.02 * SR)) / SR) * np.exp(-np.arange(int(0.02 * SR)) / 80.0)
    for b in np.arange(phase % PERIOD, SECONDS - 0.05, PERIOD):
        i = int(b * SR)
        x[i: i + burst.size] += 0.5 * burst.astype(np.float32)
    return x


def write_take(path: Path, skel: Any, quats: np.ndarray, positions: np.ndarray) -> None:
    write_bvh(path, local_to_bvh(list(skel.names), skel.parents, skel.offsets, quats, positions, 1.0 / FPS))


def tiny_checkpoint(path: Path, skel: Any, stats: dict[str, np.ndarray]) -> None:
    """A randomly initialised tiny ZeroEGGS in the checkpoint layout of docs/ARCHITECTURE.md."""
    from pipeline.model.zeggs import build_model

    torch.manual_seed(0)
    cfg = OmegaConf.to_container(compose(["model=tiny"]).model, resolve=True)
    cfg.update(n_joints=len(skel.names), audio_dim=81, dt=1.0 / FPS)
    model = build_model(cfg, dt=1.0 / FPS)
    model.set_stats(stats)
    path.parent.mkdir(parents=True, exist_ok=True)
    root = compose()  # the feature settings training stores with a model
    torch.save({"model": model.state_dict(), "model_cfg": cfg,
                "skeleton": {"names": list(skel.names), "parents": [int(p) for p in skel.parents],
                             "offsets": np.asarray(skel.offsets).tolist()},
                "audio": OmegaConf.to_container(root.audio), "features": OmegaConf.to_container(root.features)}, path)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Raw takes, data manifest, features and stats, a model, and two output sets as the generate stage writes them."""
    root = tmp_path_factory.mktemp("eval")
    skel = zeggs_skeleton()
    rng = np.random.default_rng(0)
    raw = root / "raw"
    raw.mkdir()
    rows, params_json, phases, feats = [], {"styles": {}, "takes": {}}, {}, []
    number = 0
    for style, (arm, sway) in STYLES.items():
        params_json["styles"][style] = {"arm": arm, "sway_amp": sway, "stroke_dir": [0.1, -0.8, 0.6]}
        for k in range(TAKES):
            number += 1
            take = f"{number:03d}_{style}_{k}_x_1_0"
            a, s, ph = arm + rng.normal(0, 4), max(0.2, sway + rng.normal(0, 0.3)), float(rng.uniform(0, PERIOD))
            q, p = take_motion(skel, a, s, ph, rng)
            write_take(raw / f"{take}.bvh", skel, q, p)
            sf.write(raw / f"{take}.wav", beat_wave(ph), SR)
            split = "heldout" if k == TAKES - 1 else "train"
            rows.append({"take": take, "style": style, "bvh": str(raw / f"{take}.bvh"), "wav": str(raw / f"{take}.wav"),
                         "frames": len(q), "seconds": SECONDS, "split": split})
            params_json["takes"][take] = {"style": style,
                                          "params": {"arm": a, "sway_amp": s, "stroke_dir": [0.1, -0.8, 0.6]},
                                          "strokes": {"apex_s": list(np.arange(ph, SECONDS, PERIOD))}}
            phases[take] = (a, s, ph)
            f = extract(q, p, skel.parents, list(skel.names), 1 / FPS)
            feats.append((take, style, split, f.anim))
    (raw / "style_params.json").write_text(json.dumps(params_json))
    processed = root / "processed"
    (processed / "features").mkdir(parents=True)
    gt = pd.DataFrame(rows)
    gt.to_csv(processed / "manifest.csv", index=False)
    anim = np.concatenate([a for *_, a in feats]).astype(np.float32)
    starts = np.cumsum([0] + [len(a) for *_, a in feats])
    pd.DataFrame({"clip": [t for t, *_ in feats], "take": [t for t, *_ in feats], "style": [s for _, s, *_ in feats],
                  "mirror": False, "speed": 1.0, "start": starts[:-1], "stop": starts[1:],
                  "split": [sp for _, _, sp, _ in feats]}).to_csv(processed / "features" / "clips.csv", index=False)
    np.save(processed / "features" / "anim.npy", anim)
    audio_cfg = compose([]).audio
    np.save(processed / "features" / "audio.npy", np.concatenate(
        [speech_features(sf.read(r["wav"], dtype="float32")[0], SR, audio_cfg, len(a), FPS)
         for r, (*_, a) in zip(rows, feats)]))
    y = anim[:, :-3].astype(np.float64)
    stats = {"anim_input_mean": anim.mean(0), "anim_input_std": np.maximum(anim.std(0), 1e-3),
             "anim_output_mean": y.mean(0).astype(np.float32),
             "anim_output_std": np.maximum(y.std(0), 1e-3).astype(np.float32),
             "audio_input_mean": np.zeros(81, np.float32), "audio_input_std": np.ones(81, np.float32)}
    np.savez(processed / "features" / "stats.npz", **stats)
    models = root / "models"
    tiny_checkpoint(models / "all" / "checkpoint.pt", skel, stats)
    (models / "all" / "plots").mkdir()
    pd.DataFrame({"step": np.arange(0, 100, 10), "total": np.linspace(2, 1, 10),
                  "kl": np.linspace(0.1, 0.01, 10)}).to_csv(models / "all" / "plots" / "loss.csv", index=False)

    # "Generated" clips: a stand-in model that follows the example's parameters and the audio's beats.
    outputs = root / "outputs"
    for set_name, styles, model in (("heldout", list(STYLES), "all"), ("unseen", ["Speech"], "no_oration")):
        out = outputs / set_name
        out.mkdir(parents=True)
        mrows = []
        for r in rows:
            if r["split"] != "heldout" or r["style"] not in styles:
                continue
            examples = [r["take"]] + [o["take"] for o in rows
                                      if o["style"] == r["style"] and o["take"] != r["take"]][:1]
            for ex in examples:
                a, s, _ = phases[ex]
                ph = phases[r["take"]][2]
                for seed in (1, 2):
                    g = np.random.default_rng(seed)
                    q, p = take_motion(skel, a + g.normal(0, 1.0), s * (1 + g.normal(0, 0.05)), ph, g)
                    name = f"{r['take']}__{ex}_{seed}"
                    write_take(out / f"{name}.bvh", skel, q, p)
                    sf.write(out / f"{name}.wav", beat_wave(ph), SR)
                    mrows.append({"file": f"{name}.bvh", "audio": r["wav"], "style_source": str(raw / f"{ex}.bvh"),
                                  "frames": "", "model": f"models/{model}/checkpoint.pt", "seed": seed,
                                  "temperature": 1.0, "first_pose": "mean"})
        pd.DataFrame(mrows).to_csv(out / "manifest.csv", index=False)

    cfg = OmegaConf.to_container(compose(["model=tiny"]), resolve=True)
    cfg["paths"] = {"processed": str(processed), "models": str(models), "outputs": str(outputs),
                    "reports": str(root / "reports")}
    cfg["data"]["raw_dir"] = str(raw)
    # Small FD windows keep the eigen-decompositions cheap on tiny clips (the stage default is 30 x 17 dims).
    cfg["evaluate"]["fd"].update(window=10, stride=5, frame_components=4)
    cfg["evaluate"]["figures"].update(pca_window_s=1.0, pc_demo_seconds=1.5)
    cfg["evaluate"]["previews"].update(heldout=1, unseen=1, seconds=0.5)
    # Two shipped human clips cut to 2 s, two styles, the default two seeds: the real-speech path at test size.
    human = root / "human"
    human.mkdir()
    for clip in sorted(LJSPEECH.glob("*.wav"))[:2]:
        x, sr = sf.read(clip, dtype="float32")
        sf.write(human / clip.name, x[: 2 * sr], sr)
    cfg["evaluate"]["real_speech"].update(clips_dir=str(human), styles=["Neutral", "Happy"])
    cfg["evaluate"]["style_probe"]["min_gt_corr"] = 0.5
    return {"root": root, "cfg": cfg, "gt": gt, "skel": skel}


@pytest.fixture(scope="module")
def stage(corpus: dict[str, Any]) -> dict[str, Any]:
    """Run the stage once; its metrics.json as read back with json alone."""
    E.run(corpus["cfg"])
    reports = Path(corpus["cfg"]["paths"]["reports"])
    return {"reports": reports, "metrics": json.loads((reports / "metrics.json").read_text())}


# ---------------------------------------------------------------------------------------- the stage

def test_metrics_json_has_every_key_with_finite_values(stage: dict[str, Any]) -> None:
    m = stage["metrics"]
    assert set(m) == {"heldout", "unseen", "real_speech", "voice"}
    for key in ("beat_align", "beat_align_shifted", "margin", "wins"):
        assert m["real_speech"][key] is not None, key
    assert m["real_speech"]["n_clips"] == 2
    assert m["real_speech"]["margin"] == pytest.approx(m["real_speech"]["beat_align"]
                                                       - m["real_speech"]["beat_align_shifted"])
    assert m["voice"]["fd_to_human"] > 0
    for set_name, extra in (("heldout", HELDOUT), ("unseen", UNSEEN)):
        for key in COMMON + extra + [f"{k}_gt" for k in WITH_GT]:
            assert m[set_name].get(key) is not None, f"{set_name}.{key} missing or undefined"

    def leaves(d: Any) -> list[Any]:
        return [x for v in d.values() for x in leaves(v)] if isinstance(d, dict) else [d]

    for v in leaves(m):
        assert v is None or isinstance(v, bool) or (isinstance(v, (int, float)) and math.isfinite(v))
    assert isinstance(m["unseen"]["oration_recognized"], bool)
    assert m["heldout"]["n_clips"] == 4 * 2 * 2 and m["unseen"]["n_clips"] == 2 * 2


def test_figures_plots_and_previews_are_written(stage: dict[str, Any]) -> None:
    fig = stage["reports"] / "figures"
    expected = ["style_pca.png", "pc1_root_velocity.png", "pc2_hand_trajectories.png", "training_all.png",
                "heldout_per_style_hand_height.png", "heldout_per_style_sway.png", "heldout_per_style_beat_align.png",
                "unseen_hand_height_by_style.png", "beat_align_matched_vs_shifted.png"]
    for name in expected:
        assert (fig / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    plots = stage["reports"] / "plots"
    pca = pd.read_csv(plots / "style_pca.csv")
    assert set(pca["style"]) == set(STYLES) and np.isfinite(pca[["pc1", "pc2"]].to_numpy()).all()
    hh = pd.read_csv(plots / "heldout_style_following_hand_height.csv")
    assert len(hh) == 16 and list(hh.columns) == ["style", "example", "generated"]
    prev = sorted(p.name for p in (stage["reports"] / "previews").iterdir())
    assert sum(p.endswith(".mp4") for p in prev) == 2 and sum(p.endswith(".gif") for p in prev) == 2


def test_style_following_and_beats_reflect_how_the_outputs_were_made(stage: dict[str, Any]) -> None:
    h = stage["metrics"]["heldout"]
    # The stand-in generator copies the example's arm angle and sway: the statistics must correlate.
    assert h["style_corr_hand_height"] > 0.9
    assert h["style_corr_sway"] > 0.7
    # The motion's speed minima sit on the audio clicks; another take's clicks have another phase.
    assert h["beat_align_gt"] > h["beat_align_mismatched_gt"] + 0.1
    assert h["beat_align"] > h["beat_align_mismatched_gt"] + 0.1
    # Shifting the clicks breaks their timing: every take scores lower shifted (the clicks are periodic, so the
    # mean over shifts of a Gaussian window of sigma 3 frames on a 30-frame period is about 0.25).
    assert h["wins_shifted"] == 1.0 and h["margin_shifted"] > 0.3
    assert 0.1 < h["beat_align_shifted"] < 0.45
    # The arm-angle parameter is measurable from motion, and followed; a constant one is not a style property.
    assert "arm" in h["style_corr_params"] and h["style_corr_params"]["arm"] > 0.9
    assert not any(k.startswith("stroke_dir") for k in h["style_param_probe_r"])


def test_unseen_style_scores_follow_the_ground_truth(stage: dict[str, Any], corpus: dict[str, Any]) -> None:
    u = stage["metrics"]["unseen"]
    gt = corpus["gt"]
    heights = {}
    for r in gt.to_dict("records"):
        b = read_bvh(r["bvh"])
        q, p = bvh_to_local(b)
        from pipeline.motion.kinematics import fk

        _, gp = fk(q, p, b.parents)
        names = list(b.names)
        heights.setdefault(r["style"], []).append(gp[:, [names.index("LeftHand"), names.index("RightHand")], 1].mean())
    assert u["oration_gt_hand_height"] == pytest.approx(np.mean(heights["Speech"]), abs=1e-6)
    top = max(np.mean(v) for s, v in heights.items() if s != "Speech")
    assert u["highest_training_style_hand_height"] == pytest.approx(top, abs=1e-6)
    assert u["oration_recognized"] is bool(u["oration_hand_height"] > top)


def test_no_partial_reports_when_a_set_is_missing(corpus: dict[str, Any], tmp_path: Path) -> None:
    cfg = json.loads(json.dumps(corpus["cfg"]))
    cfg["paths"]["reports"] = str(tmp_path / "reports")
    cfg["evaluate"]["sets"] = ["heldout", "nothere"]
    with pytest.raises(UserError, match="output manifest not found"):
        E.run(cfg)
    assert not (tmp_path / "reports").exists() or not any((tmp_path / "reports").iterdir())


def test_clips_from_the_examples_first_frame_are_refused(tmp_path: Path) -> None:
    m = pd.DataFrame({"file": ["a.bvh", "b.bvh"], "first_pose": ["mean", "example"]})
    with pytest.raises(UserError, match="first_pose=mean"):
        D.check_first_pose(m, tmp_path / "manifest.csv", True)
    D.check_first_pose(m.iloc[:1], tmp_path / "manifest.csv", True)


# ---------------------------------------------------------------------------------------- the rules

def test_oration_recognized_only_above_every_training_style() -> None:
    gt = {"Speech": [150.0, 152.0], "Happy": [120.0], "Angry": [130.0, 134.0]}
    r = SF.oration_scores([140.0, 136.0], gt, "Speech")
    assert r["oration_recognized"] is True
    assert r["highest_training_style"] == "Angry" and r["highest_training_style_hand_height"] == 132.0
    assert r["oration_gt_hand_height"] == 151.0 and r["oration_hand_height_distance_to_gt"] == 13.0
    assert SF.oration_scores([131.0], gt, "Speech")["oration_recognized"] is False   # below Angry, above Happy
    assert SF.oration_scores([132.0], gt, "Speech")["oration_recognized"] is False   # equal is not above
    with pytest.raises(ValueError):
        SF.oration_scores([140.0], {"Happy": [1.0]}, "Speech")


def test_correlations_see_a_shuffled_output() -> None:
    rng = np.random.default_rng(3)
    ex = [{"hand_height": float(v)} for v in rng.normal(120, 10, 40)]
    follows = [{"hand_height": e["hand_height"] * 0.8 + 5} for e in ex]
    shuffled = [follows[i] for i in rng.permutation(40)]
    assert SF.correlations(ex, follows, ["hand_height"])["hand_height"] == pytest.approx(1.0)
    assert abs(SF.correlations(ex, shuffled, ["hand_height"])["hand_height"]) < 0.5


def test_probe_reads_a_linear_parameter_and_rejects_noise() -> None:
    rng = np.random.default_rng(4)
    desc = [{"a": float(x), "b": float(y)} for x, y in rng.normal(size=(60, 2))]
    target = [3 * d["a"] - d["b"] for d in desc]
    noise = list(rng.normal(size=60))
    probes = SF.fit_parameter_probes(desc[:40], [{"p": t, "q": n} for t, n in zip(target[:40], noise[:40])],
                                     desc[40:], [{"p": t, "q": n} for t, n in zip(target[40:], noise[40:])],
                                     alpha=1e-3, min_gt_corr=0.7)
    assert probes.measurable == ["p"] and probes.gt_corr["p"] > 0.99


def test_take_parameters_in_the_synthetic_layout_and_flat_layouts() -> None:
    styles = {"001_A_0_x_1_0": "A", "002_A_1_x_1_0": "A", "003_B_0_x_1_0": "B"}
    doc = {"seed": 1, "styles": {"A": {"h": 1.0, "dir": [0, 2]}, "B": {"h": 2.0, "dir": [1, 1]}},
           "takes": {"001_A_0_x_1_0": {"style": "A", "frames": 100, "params": {"h": 1.5, "dir": [0, 2]},
                                       "strokes": {"apex_s": [0.1, 0.2]}}}}
    p = D.take_parameters(doc, styles, styles)
    assert p["001_A_0_x_1_0"] == {"h": 1.5, "dir.0": 0.0, "dir.1": 2.0}   # the take's own, no bookkeeping
    assert p["002_A_1_x_1_0"]["h"] == 1.0 and p["003_B_0_x_1_0"]["dir.0"] == 1.0
    flat = D.take_parameters({"001_A_0_x_1_0": {"h": 3}}, styles, styles)
    assert flat["001_A_0_x_1_0"] == {"h": 3.0} and flat["003_B_0_x_1_0"] == {}


def test_json_values_are_plain_and_nan_becomes_null() -> None:
    out = E.to_json_value({"a": np.float32(1.5), "b": float("nan"), "c": np.bool_(True), "d": {"e": np.int64(2)}})
    assert json.dumps(out, allow_nan=False) == '{"a": 1.5, "b": null, "c": true, "d": {"e": 2}}'


def test_training_curves_from_csv_and_json(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text("step,loss_pos,loss_rot\n0,2,1\n10,1,0.5\n20,0.5,0.25\n")
    (tmp_path / "b.json").write_text(json.dumps({"kl": [{"step": 0, "kl": 0.3}, {"step": 5, "kl": 0.2}]}))
    c = F.read_curves(tmp_path / "a.csv")
    assert set(c) == {"loss_pos", "loss_rot"} and list(c["loss_pos"][0]) == [0, 10, 20]
    assert list(F.read_curves(tmp_path / "b.json")["kl"][1]) == [0.3, 0.2]
    png = F.training_curves("v", c, tmp_path / "t.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
