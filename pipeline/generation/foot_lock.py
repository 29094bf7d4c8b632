"""Foot locking after generation (not in the paper; `generate.foot_lock`, on in the default, off in
`generate=paper`).

The decoder's feet drift by a few cm/s while they should stand still. First the root's slow horizontal wander
(the integrated root velocity's random walk, `root_drift_s`) is taken out, so that pinned feet stay within
reach. Where a foot is then in ground contact (near its lowest height in the take and slower than
`contact_speed`), its ankle is pinned: at its mean position over the pin, or where the contact began
(`pin_at`). A pin is renewed where the foot has drifted more than `max_drift` from it (a small step, the foot
raised by `step_lift` on the way), and pins are eased in and out over `blend_s`. The leg reaches each pin by
analytic two-bone IK (hip and knee rotations; the knee bends in the plane the network gave it). The ankle then
(`ankle`) keeps the foot's world orientation over the contact, the hip taking the turn about the leg's axis as
the data's legs do (`hold`), or turns so that the toe meets its own pin (`aim_toe`), or keeps its generated
rotation (`free`). Everything above the hips is left as generated (README, issue 17).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pipeline.errors import UserError
from pipeline.motion import rotations as rot
from pipeline.motion.kinematics import fk

_EPS = 1e-8


# How the ankle turns once the leg reaches its pin: aim the toe at its own pin, hold the foot's world
# orientation over the contact (the data's feet keep theirs), or keep the generated local rotation.
ANKLE_MODES = ("aim_toe", "hold", "free")
# Where a pin stands: where its contact run began, or at the joint's mean position over the frames it holds.
PIN_AT = ("start", "mean")


@dataclass(frozen=True)
class Leg:
    """Joint indices of one leg: hip (upper leg), knee, ankle and toe."""

    hip: int
    knee: int
    ankle: int
    toe: int


def find_legs(names: Sequence[str], parents: Sequence[int]) -> list[Leg]:
    """Legs of a skeleton: every `*Foot` joint whose parent chain gives knee and hip and which has a `*Toe*` child."""
    legs = []
    for j, name in enumerate(names):
        plain = name.split(":")[-1].lower()
        if not plain.endswith("foot") or parents[j] < 0 or parents[parents[j]] < 0:
            continue
        toes = [k for k, p in enumerate(parents) if p == j and "toe" in names[k].lower()]
        if toes:
            legs.append(Leg(hip=int(parents[parents[j]]), knee=int(parents[j]), ankle=j, toe=toes[0]))
    return legs


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.sum(_unit(u) * _unit(v), axis=-1), -1.0, 1.0))


def contact_frames(pos: np.ndarray, dt: float, height: float, speed: float, up: int = 1) -> np.ndarray:
    """Frames (F,) where a joint's track (F, 3) is within `height` of its lowest point and slower than `speed`."""
    h = pos[:, up] - pos[:, up].min()
    v = np.linalg.norm(np.diff(pos, axis=0), axis=-1) / dt
    v = np.concatenate([v[:1], np.maximum(v[1:], v[:-1]), v[-1:]]) if len(v) else np.zeros(len(pos))
    return (h < height) & (v < speed)


def pin_targets(pos: np.ndarray, contact: np.ndarray, max_drift: float, at: str = "start") -> np.ndarray:
    """Per frame: where the joint is pinned, or its own position outside contact.

    A pin holds from where a contact run begins until the run ends or the joint has drifted more than
    `max_drift` from its position there; it stands at that first position (`at="start"`) or at the joint's
    mean position over the frames it holds (`at="mean"`: where the network put the foot on average, so a take
    that starts from another pose keeps the stance the network gave it)."""
    if at not in PIN_AT:
        raise ValueError(f"pin position must be one of {PIN_AT}, not {at!r}")
    out = pos.copy()
    frames = len(pos)
    t = 0
    while t < frames:  # one pass per pin, not per frame
        if not contact[t]:
            nxt = np.flatnonzero(contact[t:])
            if not nxt.size:
                break
            t += int(nxt[0])
        run_end = t + (int(np.flatnonzero(~contact[t:])[0]) if (~contact[t:]).any() else frames - t)
        drift = np.linalg.norm(pos[t:run_end] - pos[t], axis=-1)
        far = np.flatnonzero(drift > max_drift)
        stop = t + int(far[0]) if far.size else run_end
        out[t:stop] = pos[t] if at == "start" else pos[t:stop].mean(axis=0)
        t = stop
    return out


def ease(track: np.ndarray, frames: int) -> np.ndarray:
    """Moving Hann-window average over time (F, ...) with edge padding: pins switch smoothly."""
    if frames < 2 or len(track) < 2:
        return track
    w = np.hanning(frames + 2)[1:-1]
    w /= w.sum()
    pad = frames // 2
    padded = np.concatenate([np.repeat(track[:1], pad, 0), track, np.repeat(track[-1:], frames - 1 - pad, 0)])
    flat = padded.reshape(len(padded), -1)
    out = np.stack([np.convolve(flat[:, k], w, mode="valid") for k in range(flat.shape[1])], axis=-1)
    return out.reshape(track.shape)


def step_lift(pins: np.ndarray, dt: float, height: float, speed: float, up: int = 1) -> np.ndarray:
    """Eased pins (F, 3) with the foot raised while it moves between two of them: `height` cm once it moves
    faster than `speed` cm/s, in proportion below that (a step lifts the foot; it does not skate)."""
    v = np.linalg.norm(np.diff(np.delete(pins, up, axis=-1), axis=0), axis=-1) / dt
    v = np.concatenate([v[:1], 0.5 * (v[1:] + v[:-1]), v[-1:]]) if len(v) else np.zeros(len(pins))
    out = pins.copy()
    out[:, up] += height * np.clip(v / max(speed, _EPS), 0.0, 1.0)
    return out


def remove_root_drift(positions: np.ndarray, root: int, dt: float, seconds: float, up: int = 1) -> np.ndarray:
    """Local positions (F, J, 3) with the root's horizontal motion slower than `seconds` (a Hann moving average
    of that length) taken out: the root keeps its first position and its faster sway."""
    frames = int(round(seconds / dt))
    out = np.array(positions, dtype=np.float64, copy=True)
    if frames < 2 or len(out) < 2:
        return out
    horiz = [a for a in range(3) if a != up]
    slow = ease(out[:, root][:, horiz], frames)
    out[:, root, horiz] -= slow - slow[:1]
    return out


def two_bone_ik(gq: np.ndarray, gp: np.ndarray, lq: np.ndarray, leg: Leg, target: np.ndarray,
                parents: Sequence[int]) -> np.ndarray:
    """Local rotations (F, J, 4) with the leg's hip and knee turned so that the ankle reaches `target` (F, 3)."""
    a, b, c = gp[:, leg.hip], gp[:, leg.knee], gp[:, leg.ankle]
    lab, lcb = np.linalg.norm(b - a, axis=-1), np.linalg.norm(b - c, axis=-1)
    lat = np.clip(np.linalg.norm(target - a, axis=-1), np.abs(lab - lcb) + 1e-3, lab + lcb - 1e-3)
    ac_ab_0, ba_bc_0, ac_at_0 = _angle(c - a, b - a), _angle(a - b, c - b), _angle(c - a, target - a)
    ac_ab_1 = np.arccos(np.clip((lcb ** 2 - lab ** 2 - lat ** 2) / (-2.0 * lab * lat), -1.0, 1.0))
    ba_bc_1 = np.arccos(np.clip((lat ** 2 - lab ** 2 - lcb ** 2) / (-2.0 * lab * lcb), -1.0, 1.0))
    bend = np.cross(c - a, b - a)
    straight = np.linalg.norm(bend, axis=-1) < 1e-6
    if straight.any():  # a straight leg has no bend plane: use the take's mean one
        bend[straight] = _unit(bend[~straight].mean(axis=0)) if (~straight).any() else np.array([1.0, 0.0, 0.0])
    bend = _unit(bend)
    aim = np.cross(c - a, target - a)
    aim = np.where(np.linalg.norm(aim, axis=-1, keepdims=True) < 1e-9, bend, _unit(aim))
    ia, ib = rot.quat_inv(gq[:, leg.hip]), rot.quat_inv(gq[:, leg.knee])
    r0 = rot.quat_from_angle_axis(rot.quat_rotate(ia, bend) * (ac_ab_1 - ac_ab_0)[:, None])
    r1 = rot.quat_from_angle_axis(rot.quat_rotate(ib, bend) * (ba_bc_1 - ba_bc_0)[:, None])
    r2 = rot.quat_from_angle_axis(rot.quat_rotate(ia, aim) * ac_at_0[:, None])
    out = lq.copy()
    out[:, leg.hip] = rot.quat_normalize(rot.quat_mul(lq[:, leg.hip], rot.quat_mul(r0, r2)))
    out[:, leg.knee] = rot.quat_normalize(rot.quat_mul(lq[:, leg.knee], r1))
    return out


def twist_about(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The twist part (F, 4) of rotations q (F, 4) about unit axes (F, 3) (swing-twist decomposition)."""
    proj = np.sum(q[..., 1:] * axis, axis=-1, keepdims=True) * axis
    twist = np.concatenate([q[..., :1], proj], axis=-1)
    small = np.linalg.norm(twist, axis=-1, keepdims=True) < _EPS  # a half-turn swing: no defined twist
    return rot.quat_normalize(np.where(small, np.array([1.0, 0.0, 0.0, 0.0]), twist))


def _swivel_leg(gq: np.ndarray, gp: np.ndarray, lq: np.ndarray, leg: Leg, target: np.ndarray,
                parents: Sequence[int]) -> np.ndarray:
    """Local rotations with the leg turned at the hip about the hip-ankle axis by the twist, about that axis,
    of the world turn from the ankle's rotation to `target` (F, 4)."""
    axis = _unit(gp[:, leg.ankle] - gp[:, leg.hip])
    turn = twist_about(rot.quat_mul(target, rot.quat_inv(gq[:, leg.ankle])), axis)
    parent = parents[leg.hip]
    world = rot.quat_mul(turn, gq[:, leg.hip])
    out = lq.copy()
    out[:, leg.hip] = rot.quat_normalize(rot.quat_mul(rot.quat_inv(gq[:, parent]), world))
    return out


def foot_lock(quats: np.ndarray, positions: np.ndarray, names: Sequence[str], parents: Sequence[int], dt: float,
              cfg: Mapping[str, float]) -> np.ndarray:
    """Local rotations (F, J, 4) of a take with its feet pinned in ground contact (positions are unchanged)."""
    legs = find_legs(names, parents)
    if not legs or len(quats) < 3:
        return quats
    height, speed = float(cfg["contact_height"]), float(cfg["contact_speed"])
    drift, blend = float(cfg["max_drift"]), int(round(float(cfg["blend_s"]) / dt))
    lift = float(cfg["step_lift"])
    pin_at = str(cfg.get("pin_at", "start"))  # these two are absent from configs written before they existed
    ankle = str(cfg.get("ankle", "aim_toe"))
    if ankle not in ANKLE_MODES:
        raise UserError(f"generate.foot_lock.ankle must be one of {', '.join(ANKLE_MODES)}, not {ankle!r}")
    if pin_at not in PIN_AT:
        raise UserError(f"generate.foot_lock.pin_at must be one of {', '.join(PIN_AT)}, not {pin_at!r}")
    lq = np.asarray(quats, dtype=np.float64).copy()
    for leg in legs:
        gq, gp = fk(lq, positions, parents)
        def pinned(joint: int) -> tuple[np.ndarray, np.ndarray]:
            """The joint's pins (eased, lifted on steps) and its contact frames."""
            contact = contact_frames(gp[:, joint], dt, height, speed)
            return step_lift(ease(pin_targets(gp[:, joint], contact, drift, pin_at), blend), dt, lift, speed), contact

        ankle_pins, contact = pinned(leg.ankle)
        toe_pins = pinned(leg.toe)[0] if ankle == "aim_toe" else None
        # the foot's world orientation over each of the ankle's contact runs (one per run: it is not renewed
        # with the position pins), taken before the IK turns the shin
        held = rot.quat_normalize(ease(pin_targets(rot.quat_unroll(gq[:, leg.ankle]), contact, np.inf, pin_at),
                                       blend)) if ankle == "hold" else None
        lq = two_bone_ik(gq, gp, lq, leg, ankle_pins, parents)
        if ankle == "free":  # the ankle keeps its generated local rotation: the toe follows the shin
            continue
        gq, gp = fk(lq, positions, parents)
        if toe_pins is not None:
            # turn the ankle (in world space) so that the toe meets its pin, then back into the knee's space
            turn = rot.quat_between(gp[:, leg.toe] - gp[:, leg.ankle], toe_pins - gp[:, leg.ankle])
            held = rot.quat_mul(turn, gq[:, leg.ankle])
        else:
            # the turn's part about the hip-ankle axis swivels the whole leg at the hip (the ankle, on that
            # axis, stays on its pin), so the ankle takes only the rest, as the data's legs do
            lq = _swivel_leg(gq, gp, lq, leg, held, parents)
            gq, gp = fk(lq, positions, parents)
        lq[:, leg.ankle] = rot.quat_normalize(rot.quat_mul(rot.quat_inv(gq[:, leg.knee]), held))
    return lq.astype(quats.dtype)
