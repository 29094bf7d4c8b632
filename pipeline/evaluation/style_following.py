"""Style following: does a generated clip carry the statistics of its style example, and does a style never seen
in training (Oration) come out as itself?

Statistics are measured the same way on the example and on the output (pipeline.evaluation.metrics.style_stats), then
correlated over all held-out clips. Generator parameters of the synthetic corpus are measured by a linear probe
from motion descriptors, fitted on the training takes' ground truth only, so that nothing here is fitted to a
generated clip.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pipeline.evaluation import metrics as M
from pipeline.motion.skeleton import body_parts, hand_joints, side_of, side_pair
from pipeline.evaluation.data import Motion

STYLE_STATS = ("hand_height", "hand_radius", "hand_spread", "sway")


def clip_style_stats(m: Motion) -> dict[str, float]:
    """The paper's style statistics of a clip (cm, cm/s)."""
    return M.style_stats(m.positions, m.names, m.dt, m.parents)


def _find(names: Sequence[str], *candidates: str) -> int | None:
    """Index of the first candidate joint name present (case-insensitive), else None."""
    low = [n.lower() for n in names]
    return next((low.index(c.lower()) for c in candidates if c.lower() in low), None)


def _period(x: np.ndarray, dt: float) -> float:
    """Mean period (s) of an oscillation from its mean crossings (the clip length when it never crosses)."""
    x = x - x.mean()
    crossings = np.count_nonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))
    return float(2.0 * len(x) * dt / max(crossings, 1))


def descriptors(m: Motion) -> dict[str, float]:
    """Motion descriptors from which a generator parameter can be read: the style statistics plus posture,
    stroke and idle-motion measures in the character root's space (x lateral, y up, z forward), so they do not
    depend on where the take faces. Joints a skeleton lacks give 0 (the same for every clip of it)."""
    out = dict(clip_style_stats(m))
    p, dt, names = m.local, m.dt, m.names
    left, right = hand_joints(names, m.parents)
    wrists = p[:, [left, right]]
    hips = int(np.flatnonzero(np.asarray(m.parents) < 0)[0])
    head = _find(names, "Head")
    head = head if head is not None else int(np.argmax(p[0, :, 1]))
    neck = _find(names, "Neck", "Neck1")
    neck = neck if neck is not None else m.parents[head]
    spine = _find(names, "Spine2", "Spine1", "Spine")
    wrist_speed = M.joint_speed(wrists, dt)
    head_rel = p[:, head] - p[:, neck]
    out.update({
        "hand_height_std": float(wrists[..., 1].mean(axis=1).std()),
        "hand_forward": float(wrists[..., 2].mean()),
        "hand_lateral": float(np.abs(wrists[..., 0]).mean()),
        "wrist_speed": float(wrist_speed.mean()),
        "wrist_speed_p95": float(np.percentile(wrist_speed, 95)),
        "wrist_speed_lr_corr": float(np.nan_to_num(np.corrcoef(wrist_speed[:, 0], wrist_speed[:, 1])[0, 1])),
        "wrist_accel": float(M.joint_accel(wrists, dt).mean()),
        "head_height": float(p[:, head, 1].mean()),
        "head_forward": float((p[:, head, 2] - p[:, hips, 2]).mean()),
        "head_pitch_offset": float(head_rel[:, 2].mean()),
        "head_roll_offset": float(head_rel[:, 0].mean()),
        "head_motion": float(np.linalg.norm(np.diff(head_rel, axis=0), axis=-1).mean() / dt),
        "hips_lateral_std": float(p[:, hips, 0].std()),
        "hips_height_std": float(m.positions[:, hips, 1].std()),
        "sway_period": _period(p[:, hips, 0], dt),
        "root_disp_std": float(np.linalg.norm(m.positions[:, hips][:, [0, 2]].std(axis=0))),
    })
    arm, fore, foot = side_pair(names, "Arm"), side_pair(names, "ForeArm"), side_pair(names, "Foot")
    ref_y = p[:, spine, 1] if spine is not None else p[:, hips, 1]
    out["shoulder_height"] = float((p[:, list(arm), 1].mean(axis=1) - ref_y).mean()) if arm else 0.0
    out["elbow_lateral"] = float(np.abs(p[:, list(fore), 0]).mean()) if fore else 0.0
    out["stance"] = float(np.abs(p[:, foot[0], 0] - p[:, foot[1], 0]).mean() / 2) if foot else 0.0
    fingers = body_parts(names, m.parents).get("fingers")
    if fingers is not None and fingers.size:
        side = np.array([side_of(names[j]) == "left" for j in fingers])
        wrist_of = np.where(side, left, right)
        out["finger_speed"] = float(M.joint_speed(p[:, fingers], dt).mean())
        out["finger_reach"] = float(np.linalg.norm(p[:, fingers] - p[:, wrist_of], axis=-1).mean())
    else:
        out["finger_speed"] = out["finger_reach"] = 0.0
    return out


def correlations(example: Sequence[Mapping[str, float]], output: Sequence[Mapping[str, float]],
                 keys: Sequence[str]) -> dict[str, float]:
    """Pearson correlation over clips between the example's and the output's value of every statistic."""
    return {k: M.pearson([e[k] for e in example], [o[k] for o in output]) for k in keys}


# ----------------------------------------------------------------------------------------------------------
# Generator parameters through a linear probe
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Probe:
    """Ridge regression from standardised descriptors to one generator parameter."""

    keys: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    coef: np.ndarray
    intercept: float

    def predict(self, desc: Sequence[Mapping[str, float]]) -> np.ndarray:
        """The parameter as read from each clip's descriptors."""
        x = np.array([[d[k] for k in self.keys] for d in desc], dtype=np.float64)
        return ((x - self.mean) / self.std) @ self.coef + self.intercept


def fit_probe(desc: Sequence[Mapping[str, float]], target: Sequence[float], alpha: float) -> Probe:
    """Fit the probe on ground-truth clips (closed-form ridge on standardised descriptors)."""
    keys = tuple(sorted(desc[0]))
    x = np.array([[d[k] for k in keys] for d in desc], dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    mean, std = x.mean(axis=0), x.std(axis=0)
    std = np.where(std < 1e-12, 1.0, std)
    z = (x - mean) / std
    coef = np.linalg.solve(z.T @ z + alpha * np.eye(z.shape[1]), z.T @ (y - y.mean()))
    return Probe(keys, mean, std, coef, float(y.mean()))


@dataclass
class ParameterProbes:
    """Probes of the measurable generator parameters, and how well each reads the held-out ground truth."""

    probes: dict[str, Probe]
    gt_corr: dict[str, float]          # every parameter that varies: probe vs truth on held-out takes
    measurable: list[str]


def fit_parameter_probes(train_desc: Sequence[Mapping[str, float]], train_params: Sequence[Mapping[str, float]],
                         test_desc: Sequence[Mapping[str, float]], test_params: Sequence[Mapping[str, float]],
                         alpha: float, min_gt_corr: float) -> ParameterProbes:
    """Fit one probe per generator parameter on training takes; keep those that read held-out takes well."""
    names = sorted(set.intersection(*(set(p) for p in list(train_params) + list(test_params))))
    probes, gt_corr, measurable = {}, {}, []
    for name in names:
        y_train = np.array([p[name] for p in train_params])
        y_test = np.array([p[name] for p in test_params])
        if np.ptp(y_train) == 0 or np.ptp(y_test) == 0:
            continue  # a constant parameter is no property of a style
        probe = fit_probe(train_desc, y_train, alpha)
        r = M.pearson(probe.predict(test_desc), y_test)
        gt_corr[name] = r
        if np.isfinite(r) and r >= min_gt_corr:
            probes[name] = probe
            measurable.append(name)
    return ParameterProbes(probes, gt_corr, measurable)


# ----------------------------------------------------------------------------------------------------------
# Unseen style
# ----------------------------------------------------------------------------------------------------------

def oration_scores(generated_hand_heights: Sequence[float], gt_hand_heights: Mapping[str, Sequence[float]],
                   unseen_style: str) -> dict[str, float | bool | str]:
    """The unseen style's generated mean hand height beside its ground truth and the highest training style's.

    `oration_recognized`: the generated mean lies above every training style's ground-truth mean, i.e. the
    model put the hands where no style it was trained on has them.
    """
    if unseen_style not in gt_hand_heights or not len(gt_hand_heights[unseen_style]):
        raise ValueError(f"no ground truth of the unseen style {unseen_style!r}")
    training = {s: float(np.mean(v)) for s, v in gt_hand_heights.items() if s != unseen_style and len(v)}
    if not training:
        raise ValueError("no ground truth of any training style")
    if not len(generated_hand_heights):
        raise ValueError("no generated clip of the unseen style")
    gen = float(np.mean(generated_hand_heights))
    gt = float(np.mean(gt_hand_heights[unseen_style]))
    top = max(training, key=training.__getitem__)
    return {
        "oration_recognized": bool(all(gen > v for v in training.values())),
        "oration_hand_height": gen,
        "oration_gt_hand_height": gt,
        "oration_hand_height_distance_to_gt": abs(gen - gt),
        "highest_training_style_hand_height": training[top],
        "highest_training_style": top,
    }
