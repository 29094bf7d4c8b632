"""The synthetic corpus (`synthesize` stage): speech-like audio and 75-joint gesture motion timed to it.

`python -m pipeline.data.synthetic [key=value ...]` reads params.yaml (`synth`, `paths.synthetic`,
`data.styles`, `seed`) and writes, atomically, `paths.synthetic` (`data/synthetic/`, its only output; the
user's data under `data/raw/` is never touched): `NNN_Style_K_x_1_0.bvh` (60 fps) and
`.wav` (48 kHz mono, 16 bit) pairs, `info.csv` (the real dataset's columns that matter) and
`style_params.json` (every generator parameter per style and per take, the stroke times and the measured
hand height, spread and sway of every take, so that evaluation can check that generated motion follows them).

The voice is `synth.voice`: `formant` (pipeline/data/speech_synth.py, a source-filter voice reading its own
plan) or `espeak` (pipeline/data/espeak.py, espeak-ng timed by its word and phoneme events); with
`synth.room.enabled`, a drawn microphone and room are applied to it (pipeline/data/room.py). Either way the
motion is timed to the returned SpeechEvents.

The motion is built from a few signals, all vectorised over frames:
- beat strokes: hits a fixed lag after stressed syllables' onsets; within a phrase the hands travel a loop
  from hit to hit (a circle through the hit, across the arm, at the style's stroke speed) so that the
  speed falls to zero only at the hits (a speed minimum is what beat metrics detect); a run of strokes is
  prepared from rest and returns to it, the rest moment on a syllable onset;
- hands at the style's hold position while gesturing, lower and closer at rest (in pauses);
- body sway (hips circling, with a short period so that a 4 s example shows whole cycles), bounce and idle
  noise, all on a clock that stops at the hits and at the rest moments, so that the body punctuates the
  beat with the hands;
- posture: spine lean, head pitch and tilt, shoulder shrug, finger curl; chest, head and hips follow the
  stroke loops a little.
Hands are placed by analytic two-bone IK at targets given in cm in the chest's ground frame, so the hold
height and spread of a style are what its parameters say (the order of shoulder rotations cannot make raised
hands drift apart); legs are solved the same way to ankles fixed on the ground (feet planted).
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
import soundfile as sf
from omegaconf import DictConfig, OmegaConf
from scipy.ndimage import gaussian_filter1d
from tqdm import tqdm

from pipeline.data.espeak import ESPEAK_KEYS, espeak_speech
from pipeline.data.room import ROOM_KEYS, apply_room
from pipeline.data.speech_synth import SPEECH_KEYS, SpeechEvents, synthesize_speech
from pipeline.data.zeggs_skeleton import standing_hips_height, toe_radius, zeggs_skeleton
from pipeline.errors import UserError
from pipeline.io import atomic_dir
from pipeline.motion import rotations as rot
from pipeline.motion.bvh import local_to_bvh, write_bvh
from pipeline.motion.skeleton import Skeleton
from pipeline.workers import results_in_order, worker_count

log = logging.getLogger(__name__)

STYLE_KEYS = (
    "hand_height", "hand_spread", "hand_forward", "pause_drop", "stroke_amp", "stroke_dur", "stroke_prob",
    "stroke_dir", "two_hand", "lean", "head_pitch", "head_roll", "head_look", "nod", "shake", "sway_amp",
    "sway_period", "sway_yaw", "bob", "idle_amp", "idle_freq", "finger_curl", "finger_open", "shrug",
    "elbow_out", "stance",
)
# Settings of `synth.motion` (the same for every style) and of `synth` itself that the generator reads.
MOTION_KEYS = (
    "ankle_forward", "bob_stroke", "chest_stroke", "finger_joint_weights", "finger_spread", "hit_pause_s", "hit_ramp_s",
    "idle_finger_deg", "idle_hand_cm", "idle_head_deg", "idle_spine_deg", "knee_reach", "look_freq",
    "loop_max_scale", "loop_max_gap_s", "loop_width", "other_hand", "pause_narrow_cm", "prep_scale", "rest_pause",
    "spine_follow", "stroke_lag_s", "stroke_min_gap", "sway_fore_aft", "toe_out", "wrist_stroke",
)
SYNTH_KEYS = ("takes_per_style", "heldout_per_style", "take_seconds", "sample_rate", "voice", "timing",
              "acoustic_onset", "speech", "espeak", "room", "motion", "jitter", "styles")
VOICES = ("formant", "espeak")
TIMINGS = ("events", "acoustic")
ACOUSTIC_KEYS = ("sample_rate", "hop_s", "window_s", "stroke_lag_s")
# Parameters that a per-take draw may not push below these values.
_FLOORS = {"stroke_amp": 0.0, "stroke_dur": 0.12, "sway_amp": 0.0, "sway_period": 0.8, "sway_yaw": 0.0,
           "bob": 0.0, "finger_curl": 0.0, "hand_spread": 8.0}
_UP = np.array([0.0, 1.0, 0.0])
_FORWARD = np.array([0.0, 0.0, 1.0])
_PALM = np.array([0.0, -1.0, 0.0])  # palm normal of both hands in the T-pose


# ------------------------------------------------------------------------------------------ rotations (F, 3, 3)


def _rot_axis(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (F, 3, 3) about a fixed unit `axis` by `angle` (F,) radians (Rodrigues)."""
    x, y, z = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _rx(a: np.ndarray) -> np.ndarray:
    return _rot_axis(np.array([1.0, 0.0, 0.0]), a)


def _ry(a: np.ndarray) -> np.ndarray:
    return _rot_axis(np.array([0.0, 1.0, 0.0]), a)


def _rz(a: np.ndarray) -> np.ndarray:
    return _rot_axis(np.array([0.0, 0.0, 1.0]), a)


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """m (F, 3, 3) applied to v (F, 3) or (3,)."""
    return np.einsum("fij,fj->fi", m, np.broadcast_to(v, m.shape[:-1]))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _frame(direction: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Orthonormal frames (columns: direction, normal made orthogonal to it, their cross product)."""
    d = _unit(direction)
    n = _unit(normal - np.sum(normal * d, axis=-1, keepdims=True) * d)
    return np.stack([d, n, np.cross(d, n)], axis=-1)


def _soft_limit(x: np.ndarray, knee: float, limit: float) -> np.ndarray:
    """Identity below `knee`, then bending smoothly (C1) towards `limit`."""
    span = limit - knee
    return np.where(x < knee, x, knee + span * np.tanh((x - knee) / span))


def two_bone_ik(
    root: np.ndarray, target: np.ndarray, pole: np.ndarray, a: float, b: float, reach: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Middle-joint and end positions (F, 3) of a two-bone chain of lengths a, b from `root` towards `target`.

    The chain bends in the plane of root, target and the `pole` point; the target distance is limited
    smoothly to reach[1] x (a + b) (from reach[0] x (a + b) on) so that the chain never locks straight.
    """
    d = target - root
    c = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(c, 1e-9)[:, None]
    c = _soft_limit(c, reach[0] * (a + b), reach[1] * (a + b))
    c = np.maximum(c, abs(a - b) + 0.05 * (a + b))
    cos_a = np.clip((a * a + c * c - b * b) / (2.0 * a * c), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a**2)
    pv = pole - root
    v = _unit(pv - np.sum(pv * u, axis=-1, keepdims=True) * u)
    middle = root + a * (cos_a[:, None] * u + sin_a[:, None] * v)
    return middle, root + c[:, None] * u


# ------------------------------------------------------------------------------------------------- signals


def smooth_noise(rng: np.random.Generator, n: int, freq: float, fps: float, size: int = 1) -> np.ndarray:
    """Band-limited noise (n, size), unit standard deviation, changing at about `freq` Hz."""
    sigma = max(fps / (2.0 * np.pi * max(freq, 1e-3)), 0.5)
    pad = int(4 * sigma) + 1
    white = rng.standard_normal((n + 2 * pad, size))
    # A Gaussian filter of white noise has std 1 / sqrt(2 sqrt(pi) sigma); undo that.
    out = gaussian_filter1d(white, sigma, axis=0, mode="wrap") * np.sqrt(2.0 * np.sqrt(np.pi) * sigma)
    return out[pad:pad + n]


def ramp_progress(x: np.ndarray, duration: float, ramp: float) -> np.ndarray:
    """Progress 0 -> 1 along a segment of `duration` s whose rate rises smoothly over the first `ramp` s, stays
    constant and falls over the last `ramp` s: every hit is left and reached the same way, however long the
    segment, so its speed minimum is sharp and symmetric."""
    tau = min(ramp, 0.5 * duration)

    def rising(z: np.ndarray) -> np.ndarray:  # integral of smoothstep(z / tau)
        y = np.clip(z / tau, 0.0, 1.0)
        return tau * (y**3 - 0.5 * y**4) + np.maximum(z - tau, 0.0)

    x = np.clip(x, 0.0, duration)
    return (rising(x) - rising(x - duration + tau)) / (duration - tau)


def plan_strokes(
    events: SpeechEvents, params: Mapping[str, Any], motion: Mapping[str, Any], rng: np.random.Generator
) -> np.ndarray:
    """Strokes (N, 4): hit time (s), right-hand weight, left-hand weight, relative amplitude.

    A stressed syllable gets a stroke with probability stroke_prob, unless it comes sooner than
    stroke_min_gap x stroke_dur after the previous hit. One-handed strokes still move the other hand a little.
    """
    lag = float(motion["stroke_lag_s"])
    gap = float(motion["stroke_min_gap"]) * float(params["stroke_dur"])
    rows: list[tuple[float, float, float, float]] = []
    for onset in events.onset[events.stress]:
        if rng.random() >= params["stroke_prob"]:
            continue
        hit = onset + lag
        if rows and hit - rows[-1][0] < gap:
            continue
        if rng.random() < params["two_hand"]:
            hands = (1.0, 1.0)
        else:
            other = float(motion["other_hand"])
            hands = (1.0, other) if rng.random() < 0.5 else (other, 1.0)
        rows.append((hit, hands[0], hands[1], float(rng.uniform(0.8, 1.2))))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


@dataclass
class BeatTrack:
    """Stroke state per frame: loop angle psi (0 at a hit), rest-to-hit factor r (0 at rest), per-hand weight
    (F, 2), and `loop`, the radius of the loop between two hits relative to the hit offset (0 outside loops)."""

    psi: np.ndarray
    r: np.ndarray
    weight: np.ndarray
    loop: np.ndarray
    rests: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (R, 2): rest time, room either side

    def offset(self) -> tuple[np.ndarray, np.ndarray]:
        """Hand offsets from the hold position (F, 2) along the stroke axis and across it, in units of the hit
        offset: preparation and return spiral between rest and the hit; a loop is a circle through the hit."""
        in_loop = self.loop > 0
        along = np.where(in_loop, 1.0 + self.loop * (np.cos(self.psi) - 1.0), self.r * np.cos(self.psi))
        across = np.where(in_loop, self.loop * np.sin(self.psi), self.r * np.sin(self.psi))
        return along[:, None] * self.weight, across[:, None] * self.weight

    def activation(self, hand: int | None = None) -> np.ndarray:
        """1 at a hit, lower along a loop, 0 at rest; `hand` None: the larger of both hands."""
        w = self.weight.max(axis=1) if hand is None else self.weight[:, hand]
        in_loop = self.loop > 0
        return np.where(in_loop, 1.0 + 0.5 * self.loop * (np.cos(self.psi) - 1.0),
                        self.r * 0.5 * (1.0 + np.cos(self.psi))) * w

    def quadrature(self, hand: int | None = None) -> np.ndarray:
        """The sideways component (sin psi) that keeps body parts moving between hits."""
        w = self.weight.max(axis=1) if hand is None else self.weight[:, hand]
        return np.where(self.loop > 0, self.loop, self.r) * np.sin(self.psi) * w


def _rest_time(lo: float, hi: float, onsets: np.ndarray, phrase_starts: np.ndarray, margin: float) -> float:
    """Moment between two unlinked hits at which the hands are at rest: the next phrase's first syllable if
    a phrase starts in between, else the syllable closest to the middle (so that this speed minimum, too,
    falls on a syllable onset); the middle if no syllable fits."""
    starts = phrase_starts[(phrase_starts > lo + margin) & (phrase_starts < hi - margin)]
    if starts.size:
        return float(starts[-1])
    inside = onsets[(onsets > lo + margin) & (onsets < hi - margin)]
    if inside.size:
        return float(inside[np.abs(inside - 0.5 * (lo + hi)).argmin()])
    return 0.5 * (lo + hi)


def _snap(times: np.ndarray, anchors: np.ndarray, reach: float) -> np.ndarray:
    """Each time moved to the nearest anchor if one lies within `reach` s, else kept."""
    if anchors.size == 0 or times.size == 0:
        return times
    d = np.abs(times[:, None] - anchors[None, :])
    near = anchors[d.argmin(axis=1)]
    return np.where(d.min(axis=1) <= reach, near, times)


def beat_track(strokes: np.ndarray, events: SpeechEvents, t: np.ndarray, params: Mapping[str, Any],
               motion: Mapping[str, Any]) -> BeatTrack:
    """Beat strokes as loops: between two hits of one phrase the hand travels a loop (up, then down into the
    next hit), so its speed falls to zero only at the hits. Between hits too far apart (or in different
    phrases) the hands return to rest and prepare the next stroke from there, the turn-around again on a
    syllable onset; the first stroke is prepared from a syllable onset, the last returns to rest."""
    F = t.size
    psi, r, weight, loop = np.zeros(F), np.zeros(F), np.zeros((F, 2)), np.zeros(F)
    if strokes.size == 0:
        return BeatTrack(psi, r, weight, loop)
    lag = float(motion["stroke_lag_s"])
    hits = strokes[:, 0]
    w = strokes[:, 1:3] * strokes[:, 3:4]
    phrase = np.searchsorted(events.phrases[:, 0], hits - lag, side="right")
    # Rests fall on syllable onsets: the heard ones under acoustic timing (a phrase's start moved to the
    # nearest heard onset within half a stroke), else the planned ones.
    anchors = events.heard if events.heard.size else events.onset
    onsets = anchors + lag
    phrase_starts = _snap(events.phrases[:, 0], anchors, 0.5 * float(params["stroke_dur"])) + lag
    prep_s = float(motion["prep_scale"]) * float(params["stroke_dur"])
    margin = 0.5 * float(params["stroke_dur"])
    max_gap = float(motion["loop_max_gap_s"])
    ramp = float(motion["hit_ramp_s"])
    n = hits.size
    linked = np.zeros(n, dtype=bool)  # linked[i]: a loop joins hit i to hit i + 1
    linked[:-1] = (np.diff(hits) <= max_gap) & (phrase[1:] == phrase[:-1])
    # Loops run at the style's stroke speed (a loop of stroke_amp across in 2 x stroke_dur): longer gaps give
    # larger loops, up to loop_max_scale, so that every hit is entered and left at the same speed.
    half = 0.5 * float(params["stroke_amp"])
    speed = np.pi * 2.0 * half / (2.0 * float(params["stroke_dur"]))
    rest = np.empty(n + 1)  # rest[i]: the hands are at rest here, before hit i (unlinked pairs only)
    rest[0] = _rest_time(hits[0] - 2.0 * prep_s - margin, hits[0], onsets, phrase_starts, margin)
    rest[0] = min(max(rest[0], hits[0] - 2.0 * prep_s), hits[0] - margin)
    rest[n] = hits[-1] + prep_s
    for i in range(n - 1):
        rest[i + 1] = np.nan if linked[i] else _rest_time(hits[i], hits[i + 1], onsets, phrase_starts, margin)
    for i in range(n):
        if linked[i]:
            seg = (t >= hits[i]) & (t < hits[i + 1])
            u = ramp_progress(t[seg] - hits[i], hits[i + 1] - hits[i], ramp)
            psi[seg] = 2.0 * np.pi * u
            r[seg] = 1.0
            cruise = hits[i + 1] - hits[i] - min(ramp, 0.5 * (hits[i + 1] - hits[i]))
            loop[seg] = min(speed * cruise / (2.0 * np.pi) / max(half, 1e-6), float(motion["loop_max_scale"]))
            weight[seg] = w[i] + (w[i + 1] - w[i]) * u[:, None]
        else:  # return to rest
            seg = (t >= hits[i]) & (t < rest[i + 1])
            r[seg] = 1.0 - ramp_progress(t[seg] - hits[i], rest[i + 1] - hits[i], ramp)
            weight[seg] = w[i]
        if i == 0 or not linked[i - 1]:  # preparation from rest: up, then down into the hit
            seg = (t >= rest[i]) & (t < hits[i])
            u = ramp_progress(t[seg] - rest[i], hits[i] - rest[i], ramp)
            r[seg] = u
            psi[seg] = np.pi * (1.0 + u)
            weight[seg] = w[i]
    # Rest moments between runs (not before the first or after the last run) and the time around them.
    inner = np.flatnonzero(~linked[:-1]) + 1
    room = np.minimum(rest[inner] - hits[inner - 1], hits[inner] - rest[inner])
    return BeatTrack(psi, r, weight, loop, np.stack([rest[inner], room], axis=1).reshape(-1, 2))


def beat_clock(stops: np.ndarray, widths: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Warped time (F,) that runs at rate 1 except around each stop, where it slows to a standstill (raised
    cosine dip of half-width `widths` s); background motion driven by it stands still at the stops."""
    if stops.size == 0:
        return t.copy()
    x = (t[:, None] - stops[None, :]) / np.maximum(widths, 1e-6)[None, :]
    dip = np.where(np.abs(x) < 1.0, 0.5 * (1.0 + np.cos(np.pi * x)), 0.0).max(axis=1)
    rate = 1.0 - dip
    dt = t[1] - t[0] if t.size > 1 else 1.0
    return np.concatenate([[t[0]], t[0] + np.cumsum(0.5 * (rate[1:] + rate[:-1])) * dt])


def loop_axes(stroke_dir: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Unit stroke direction (into a hit) and the loop's second axis (forward or up, orthogonal to it)."""
    d = _unit(np.asarray(stroke_dir, dtype=np.float64))
    ref = _FORWARD if abs(d @ _FORWARD) < 0.8 else _UP
    perp = _unit(ref - (ref @ d) * d)
    return d, perp


# -------------------------------------------------------------------------------------------------- a take


@dataclass
class Take:
    """One generated take: local rotations (F, J, 4), local positions (F, J, 3), strokes and measurements."""

    quats: np.ndarray
    positions: np.ndarray
    strokes: np.ndarray
    measured: dict[str, float]


def _curl_axis(child_offset: np.ndarray) -> np.ndarray:
    """Axis that flexes a finger (or the wrist) whose bone points along `child_offset` towards the palm."""
    return _unit(np.cross(_unit(child_offset), _PALM))


def generate_motion(
    skel: Skeleton,
    params: Mapping[str, Any],
    events: SpeechEvents,
    n_frames: int,
    fps: float,
    motion: Mapping[str, Any],
    rng: np.random.Generator,
) -> Take:
    """Motion of one take of the style `params`, timed to the speech `events` (all draws from `rng`)."""
    names = list(skel.names)
    J = len(names)
    ix = {n: i for i, n in enumerate(names)}
    off = skel.offsets
    parents = skel.parents
    F = n_frames
    t = np.arange(F) / fps
    deg = np.pi / 180.0
    idle = float(params["idle_amp"])
    ifreq = float(params["idle_freq"])

    strokes = plan_strokes(events, params, motion, rng)
    beats = beat_track(strokes, events, t, params, motion)
    s_any = beats.activation()
    q_any = beats.quadrature()
    # Background motion (sway, bounce, idle) runs on a clock that stops briefly at every hit, so that the whole
    # body punctuates the beat and a hit is a speed minimum of the body, not only of the hands.
    # It stops at the rest moments between runs of strokes too (in pauses), where the hands come to rest.
    stops = np.concatenate([strokes[:, 0], beats.rests[:, 0]])
    widths = np.concatenate([np.full(len(strokes), float(motion["hit_pause_s"])),
                             float(motion["rest_pause"]) * beats.rests[:, 1]])
    tw = beat_clock(stops, widths, t)

    def noise(freq: float, size: int = 1) -> np.ndarray:
        raw = smooth_noise(rng, F, freq, fps, size)
        pos = np.clip(tw * fps, 0.0, F - 1.0)
        lo = np.floor(pos).astype(int)
        hi = np.minimum(lo + 1, F - 1)
        frac = (pos - lo)[:, None]
        return raw[lo] * (1.0 - frac) + raw[hi] * frac

    # Hips: sway (lateral and fore-aft ellipse), yaw with the sway, bounce at twice the rate, dips on strokes.
    hips_h = standing_hips_height(skel, float(motion["knee_reach"]))
    w = 2.0 * np.pi / float(params["sway_period"])
    phase = rng.uniform(0.0, 2.0 * np.pi, 3)
    sway = np.sin(w * tw + phase[0])
    amp = float(params["sway_amp"])
    bob = float(params["bob"])
    hips_pos = np.stack(
        [
            amp * sway + 0.3 * idle * noise(0.3 * ifreq)[:, 0],
            # Bounce only dips below the standing height, so that the knees never have to straighten.
            hips_h - bob * (0.5 + 0.5 * np.sin(2.0 * w * tw + phase[1])) - bob * motion["bob_stroke"] * s_any,
            # A quarter period behind the lateral sway: the hips circle, at a nearly constant speed.
            motion["sway_fore_aft"] * amp * np.cos(w * tw + phase[0]) + 0.5 * bob * motion["bob_stroke"] * q_any,
        ],
        axis=1,
    )
    hips_yaw = float(params["sway_yaw"]) * deg * np.cos(w * tw + phase[0]) + idle * deg * noise(0.3 * ifreq)[:, 0]
    hips_roll = 0.6 * amp * deg * sway
    local = np.tile(np.eye(3), (F, J, 1, 1))
    local[:, 0] = _ry(hips_yaw) @ _rz(hips_roll)

    # Spine: lean, counter-roll, chest pitch on strokes, idle.
    lean = float(params["lean"]) * deg
    chest_beat = motion["chest_stroke"] * float(params["stroke_amp"]) / 10.0 * deg * s_any
    # The chest (and head) follow the loop sideways too, so that they never stop between hits either.
    chest_side = 0.5 * motion["chest_stroke"] * float(params["stroke_amp"]) / 10.0 * deg * q_any
    spine = ["Spine", "Spine1", "Spine2", "Spine3"]
    lean_w = [0.15, 0.25, 0.3, 0.3]
    sn = noise(ifreq, 3 * len(spine)).reshape(F, len(spine), 3)
    for k, name in enumerate(spine):
        pitch = lean * lean_w[k] + chest_beat * (k >= 2) + idle * motion["idle_spine_deg"] * deg * sn[:, k, 0]
        roll = (-motion["spine_follow"] * hips_roll / len(spine) + chest_side * (k >= 2)
                + idle * motion["idle_spine_deg"] * deg * sn[:, k, 1])
        yaw = -0.4 * hips_yaw / len(spine) + idle * motion["idle_spine_deg"] * deg * sn[:, k, 2]
        local[:, ix[name]] = _ry(yaw) @ _rx(pitch) @ _rz(roll)

    # Neck and head: pitch, tilt, looking around, nods and shakes on strokes.
    hn = noise(ifreq, 3)
    look = float(params["head_look"]) * deg * noise(motion["look_freq"])[:, 0]
    shake = float(params["shake"]) * deg * s_any * np.sin(2.0 * np.pi * 3.0 * tw)
    head_pitch = (float(params["head_pitch"]) * deg + float(params["nod"]) * deg * s_any
                  + idle * motion["idle_head_deg"] * deg * hn[:, 0])
    head_yaw = look + shake + idle * motion["idle_head_deg"] * deg * hn[:, 1]
    head_roll = (float(params["head_roll"]) * deg + 0.5 * float(params["nod"]) * deg * q_any
                 + 0.5 * idle * motion["idle_head_deg"] * deg * hn[:, 2])
    for name, share in (("Neck", 0.3), ("Neck1", 0.2), ("Head", 0.5)):
        local[:, ix[name]] = _ry(share * head_yaw) @ _rx(share * head_pitch) @ _rz(share * head_roll)

    # Clavicles, wrists and fingers, per side (x sign: right -1, left +1).
    sides = (("Right", -1.0, 0), ("Left", 1.0, 1))
    fingers = ("Thumb", "Index", "Middle", "Ring", "Pinky")
    for side, sx, h in sides:
        lift = float(params["shrug"]) * deg + np.zeros(F)
        local[:, ix[f"{side}Shoulder"]] = _rz(sx * lift)
        wrist = (motion["wrist_stroke"] * beats.activation(h) + 6.0 * idle * noise(ifreq)[:, 0]) * deg
        local[:, ix[f"{side}Hand"]] = _rot_axis(_curl_axis(off[ix[f"{side}HandMiddle1"]]), wrist)
        fn = noise(1.5 * ifreq, len(fingers))
        for k, finger in enumerate(fingers):
            extra = 0.0 if finger == "Thumb" else motion["finger_spread"][k - 1]
            curl = (float(params["finger_curl"]) * (0.5 if finger == "Thumb" else 1.0) + extra
                    - float(params["finger_open"]) * beats.activation(h)
                    + idle * motion["idle_finger_deg"] * fn[:, k]) * deg
            for seg, weight in enumerate(motion["finger_joint_weights"], start=1):
                j = ix[f"{side}Hand{finger}{seg}"]
                local[:, j] = _rot_axis(_curl_axis(off[ix[f"{side}Hand{finger}{seg + 1}"]]), weight * curl)

    # Hand targets in the chest's ground frame (x: the side, y: height above the ground, z: forward).
    hold = np.zeros((F, 2, 3))
    # At rest (between runs of strokes, in pauses) the hands sink and come closer, in step with the
    # return and the preparation of the strokes, so that the posture never moves at a hit.
    drop = float(params["pause_drop"]) * (1.0 - beats.r)
    narrow = motion["pause_narrow_cm"] * (1.0 - beats.r)
    sdir, sperp = loop_axes(params["stroke_dir"])
    along, across = beats.offset()  # (F, 2) per hand, in units of the hit offset
    half_amp = 0.5 * float(params["stroke_amp"])
    hn2 = noise(ifreq, 6).reshape(F, 2, 3)
    for side, sx, h in sides:
        hold[:, h, 0] = sx * (0.5 * float(params["hand_spread"]) - 0.5 * narrow)
        hold[:, h, 1] = float(params["hand_height"]) - drop
        hold[:, h, 2] = float(params["hand_forward"])
        hold[:, h] += idle * motion["idle_hand_cm"] * hn2[:, h]

    # Forward kinematics in parent order, solving the arms and legs by IK on the way.
    ankle_h = -off[ix["RightToeBase"], 1] + toe_radius()
    Rw = np.empty((F, J, 3, 3))
    Pw = np.empty((F, J, 3))
    chest_y_mean = None
    for j in range(J):
        p = parents[j]
        if p < 0:
            Rw[:, j] = local[:, j]
            Pw[:, j] = hips_pos
            continue
        Pw[:, j] = Pw[:, p] + _apply(Rw[:, p], off[j])
        name = names[j]
        if name.endswith("Arm") and not name.endswith("ForeArm"):
            side = name[: -len("Arm")]
            sx, h = (-1.0, 0) if side == "Right" else (1.0, 1)
            chest = Pw[:, ix["Spine3"]]
            if chest_y_mean is None:
                chest_y_mean = chest[:, 1].mean()
            fwd = _apply(Rw[:, ix["Spine3"]], _FORWARD) * [1.0, 0.0, 1.0]
            yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
            ry = _ry(yaw)
            rel = hold[:, h].copy()
            rel[:, 1] = 0.0
            target = chest * [1.0, 0.0, 1.0] + _apply(ry, rel)
            target[:, 1] = hold[:, h, 1] + (chest[:, 1] - chest_y_mean)
            pole = Pw[:, j] + _apply(ry, np.array([sx * (15.0 + 40.0 * float(params["elbow_out"])), -50.0, -25.0]))
            # The stroke loop lies across the shoulder-to-hand line (stroke_dir's first axis points away from
            # the body): the arm swings as a whole and the elbow angle stays put, so the elbow, like the hand,
            # slows down only at the hits.
            arm = _unit(target - Pw[:, j])
            d, e = _loop_plane(arm, _apply(ry, np.array([sx, 0.0, 0.0])), _apply(ry, sdir * [sx, 1.0, 1.0]),
                               _apply(ry, sperp * [sx, 1.0, 1.0]))
            target = target + half_amp * (along[:, h, None] * d + motion["loop_width"] * across[:, h, None] * e)
            self_ik(local, Rw, Pw, j, ix[f"{side}ForeArm"], ix[f"{side}Hand"], target, pole, (0.88, 0.96),
                    np.array([0.0, 0.0, 1.0]), off, parents)
        elif name.endswith("UpLeg") and not name.endswith("UpLegEnd"):
            side = name[: -len("UpLeg")]
            sx = -1.0 if side == "Right" else 1.0
            ankle = np.broadcast_to([sx * float(params["stance"]), ankle_h, motion["ankle_forward"]], (F, 3))
            pole = Pw[:, j] + np.array([sx * 6.0, -25.0, 60.0])
            knee, foot = ix[f"{side}Leg"], ix[f"{side}Foot"]
            self_ik(local, Rw, Pw, j, knee, foot, ankle, pole, (0.995, 0.9995), np.array([0.0, 0.0, -1.0]), off,
                    parents)
            # Foot flat on the ground, turned out a little; its local rotation is relative to the shin.
            shin_world = Rw[:, p] @ local[:, j] @ local[:, knee]
            foot_world = _ry(np.full(F, sx * motion["toe_out"] * deg))
            local[:, foot] = np.swapaxes(shin_world, -1, -2) @ foot_world
        Rw[:, j] = Rw[:, p] @ local[:, j]

    quats = rot.quat_unroll(rot.matrix_to_quat(local), axis=0)
    positions = np.broadcast_to(off, (F, J, 3)).copy()
    positions[:, 0] = hips_pos
    hands = Pw[:, [ix["RightHand"], ix["LeftHand"]]]
    hips_v = np.diff(Pw[:, 0, [0, 2]], axis=0) * fps
    measured = {
        "hand_height": float(hands[..., 1].mean()),
        "hand_spread": float(np.linalg.norm(hands[:, 0] - hands[:, 1], axis=-1).mean()),
        "hand_radius": float(np.linalg.norm((hands - Pw[:, None, 0])[..., [0, 2]], axis=-1).mean()),
        "sway": float(np.linalg.norm(hips_v, axis=-1).mean()),
        "shoulder_height": float(Pw[:, [ix["RightArm"], ix["LeftArm"]], 1].mean()),
        "head_height": float(Pw[:, ix["Head"], 1].mean()),
        # The background clock stops at hits and rests: sway cycles take sway_period / clock_rate seconds.
        "clock_rate": float(tw[-1] / max(t[-1], 1e-9)),
        "strokes_per_s": float(len(strokes) / max(t[-1], 1e-9)),
    }
    return Take(quats=quats, positions=positions, strokes=strokes, measured=measured)


def _loop_plane(arm: np.ndarray, side: np.ndarray, into: np.ndarray,
                across: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axes (F, 3) of a stroke loop across the arm: the first as close to the stroke direction `into` as the
    plane allows (or to `across` where `into` runs along the arm), at a fixed angle to a frame built on the
    body's side axis, so that the axes turn smoothly with the arm and never flip."""
    a1 = _unit(side - np.sum(side * arm, axis=-1, keepdims=True) * arm)
    a2 = _unit(np.cross(arm, a1))
    coef = np.array([np.mean(np.sum(into * a1, -1)), np.mean(np.sum(into * a2, -1))])
    if np.hypot(*coef) < 0.3:
        coef = np.array([np.mean(np.sum(across * a1, -1)), np.mean(np.sum(across * a2, -1))])
    coef = coef / max(np.hypot(*coef), 1e-9)
    d = coef[0] * a1 + coef[1] * a2
    return d, np.cross(arm, d)


def self_ik(
    local: np.ndarray,
    Rw: np.ndarray,
    Pw: np.ndarray,
    j: int,
    mid: int,
    end: int,
    target: np.ndarray,
    pole: np.ndarray,
    reach: tuple[float, float],
    bend: np.ndarray,
    off: np.ndarray,
    parents: np.ndarray,
) -> None:
    """Set the local rotations of joint j and its child `mid` so that `end` reaches `target` (in place).

    Each bone's rotation maps its rest frame (bone direction, hinge axis = bone x `bend`) onto the solved one
    (bone direction, normal of the chain's plane), so the middle joint is a pure hinge.
    """
    a = float(np.linalg.norm(off[mid]))
    b = float(np.linalg.norm(off[end]))
    middle, tip = two_bone_ik(Pw[:, j], target, pole, a, b, reach)
    d_up, d_lo = _unit(middle - Pw[:, j]), _unit(tip - middle)
    normal = _unit(np.cross(d_up, d_lo))
    rest_up, rest_lo = _unit(off[mid]), _unit(off[end])
    g_up = _frame(d_up, normal) @ np.swapaxes(_frame(rest_up, np.cross(rest_up, bend)), -1, -2)
    g_lo = _frame(d_lo, normal) @ np.swapaxes(_frame(rest_lo, np.cross(rest_lo, bend)), -1, -2)
    parent_world = Rw[:, parents[j]]
    local[:, j] = np.swapaxes(parent_world, -1, -2) @ g_up
    local[:, mid] = np.swapaxes(g_up, -1, -2) @ g_lo


# ------------------------------------------------------------------------------------------------ the corpus


def check_settings(synth: Mapping[str, Any]) -> None:
    """UserError naming the first setting that `synth` lacks (e.g. a params.yaml older than conf/synth)."""
    hint = " (params.yaml older than conf/synth? regenerate it: python -m pipeline.commands.params)"
    for group, keys, have in (("synth", SYNTH_KEYS, synth), ("synth.motion", MOTION_KEYS, synth.get("motion", {})),
                              ("synth.speech", SPEECH_KEYS, synth.get("speech", {}))):
        missing = [k for k in keys if k not in have]
        if missing:
            raise UserError(f"{group} lacks {', '.join(missing)}{hint}")
    if synth["voice"] not in VOICES:
        raise UserError(f"synth.voice must be one of {', '.join(VOICES)}, got {synth['voice']!r}")
    if synth["timing"] not in TIMINGS:
        raise UserError(f"synth.timing must be one of {', '.join(TIMINGS)}, got {synth['timing']!r}")
    for group, keys, have in (("synth.espeak", ESPEAK_KEYS if synth["voice"] == "espeak" else (), synth["espeak"]),
                              ("synth.room", ROOM_KEYS + ("enabled",), synth["room"]),
                              ("synth.acoustic_onset", ACOUSTIC_KEYS, synth["acoustic_onset"])):
        missing = [k for k in keys if k not in have]
        if missing:
            raise UserError(f"{group} lacks {', '.join(missing)}{hint}")


def style_table(synth: Mapping[str, Any], styles: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Every style's full parameter set (the `default` entry overridden by the style's own entry)."""
    table = synth["styles"]
    default = dict(table["default"])
    missing = [k for k in STYLE_KEYS if k not in default]
    if missing:
        raise UserError(f"synth.styles.default lacks {', '.join(missing)}")
    out = {}
    for style in styles:
        if style not in table:
            raise UserError(f"style {style!r} of data.styles has no entry in synth.styles")
        unknown = [k for k in table[style] if k not in STYLE_KEYS]
        if unknown:
            raise UserError(f"synth.styles.{style}: unknown parameter {unknown[0]!r}")
        out[style] = {**default, **dict(table[style])}
    return out


def take_params(base: Mapping[str, Any], jitter: Mapping[str, float], rng: np.random.Generator) -> dict[str, Any]:
    """A take's parameters: the style's, each jittered by its per-take standard deviation."""
    out = dict(base)
    for key in STYLE_KEYS:
        if key in jitter:
            value = float(base[key]) + float(jitter[key]) * rng.standard_normal()
            out[key] = max(value, _FLOORS.get(key, -np.inf))
    return out


def take_rng(seed: int, number: int, stream: int) -> np.random.Generator:
    """Independent generator per take and purpose (0: parameters, 1: speech, 2: motion, 3: microphone and room)."""
    return np.random.default_rng([int(seed), int(number), int(stream)])


def timecode(seconds: float, rate: int) -> str:
    """HH:MM:SS:FF as in the dataset's info.csv (FF: frames at `rate`)."""
    frames = int(round(seconds * rate))
    ss, ff = divmod(frames, rate)
    mm, ss = divmod(ss, 60)
    hh, mm = divmod(mm, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}"


def _plain(x: Any) -> Any:
    """JSON-ready copy with floats rounded (so the file is stable and readable)."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, (float, np.floating)):
        return round(float(x), 4)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def speak(duration: float, rng: np.random.Generator, sr: int, synth: Mapping[str, Any]
          ) -> tuple[np.ndarray, SpeechEvents]:
    """`duration` seconds of speech in the voice `synth.voice` selects: (wave at `sr`, its events)."""
    if synth["voice"] == "espeak":
        return espeak_speech(duration, rng, sr, synth["espeak"])
    if synth["voice"] == "formant":
        return synthesize_speech(duration, rng, sr, synth["speech"])
    raise UserError(f"synth.voice must be one of {', '.join(VOICES)}, got {synth['voice']!r}")


def acoustic_onsets(wave: np.ndarray, sr: int, cfg: Mapping[str, Any]) -> np.ndarray:
    """Onset times (s) that librosa's onset detector finds in `wave` resampled to `cfg.sample_rate`, at a hop
    of `cfg.hop_s`: the detector (and settings) that the evaluate stage scores motion beats against
    (pipeline/metrics.py, audio_onset_frames), on what a microphone heard (after the room)."""
    import librosa

    rate = int(cfg["sample_rate"])
    x = np.asarray(wave, dtype=np.float64)
    if sr != rate:
        x = librosa.resample(x, orig_sr=sr, target_sr=rate, res_type="soxr_hq")
    hop = max(1, int(round(rate * float(cfg["hop_s"]))))
    return np.asarray(librosa.onset.onset_detect(y=x.astype(np.float32), sr=rate, hop_length=hop, units="time"),
                      dtype=np.float64)


def time_to_acoustic(events: SpeechEvents, found: np.ndarray, window: Sequence[float]) -> SpeechEvents:
    """The events with each syllable's onset moved to the acoustic onset heard in it: of the `found` onsets
    from window[0] s around the syllable's start to window[1] s after its vowel starts (never past its end),
    the one nearest the vowel. A stressed syllable in which none is heard loses its stress (gets no stroke);
    an unstressed one keeps its planned onset (it only places rests)."""
    onset = events.onset
    nucleus = onset + events.consonant
    lo = onset + float(window[0])
    hi = np.minimum(nucleus + float(window[1]), onset + events.length)
    # The two found onsets either side of the vowel's start (sentinels at +-inf), the nearer inside the window.
    f = np.concatenate([[-np.inf], np.sort(np.asarray(found, dtype=np.float64)), [np.inf]])
    k = np.searchsorted(f, nucleus)
    cands = np.stack([f[k - 1], f[k]], axis=1)
    inside = (cands >= lo[:, None]) & (cands < hi[:, None])
    dist = np.where(inside, np.abs(cands - nucleus[:, None]), np.inf)
    best = cands[np.arange(onset.size), dist.argmin(axis=1)] if onset.size else onset
    heard = np.isfinite(dist.min(axis=1))
    return dataclasses.replace(events, onset=np.where(heard, best, onset), stress=events.stress & heard,
                               heard=np.sort(np.asarray(found, dtype=np.float64)))


def motion_timing(synth: Mapping[str, Any]) -> dict[str, Any]:
    """`synth.motion` with the stroke lag of `synth.timing`: after a planned onset (`events`), or after a heard
    one (`acoustic`, acoustic_onset.stroke_lag_s)."""
    lag = synth["acoustic_onset"]["stroke_lag_s"] if synth["timing"] == "acoustic" else synth["motion"]["stroke_lag_s"]
    return {**synth["motion"], "stroke_lag_s": float(lag)}


def synthesize_take(skel: Skeleton, style_params: Mapping[str, Any], synth: Mapping[str, Any], seed: int,
                    number: int, fps: float) -> tuple[dict[str, Any], np.ndarray, SpeechEvents, "Take"]:
    """One take numbered `number`: its jittered parameters, speech wave, speech events and motion."""
    prng = take_rng(seed, number, 0)
    seconds = round(float(prng.uniform(*synth["take_seconds"])), 3)
    params = take_params(style_params, synth["jitter"], prng)
    n_frames = int(round(seconds * fps))
    wave, events = speak(n_frames / fps, take_rng(seed, number, 1), int(synth["sample_rate"]), synth)
    if synth["room"]["enabled"]:
        wave, room = apply_room(wave, int(synth["sample_rate"]), take_rng(seed, number, 3), synth["room"])
        events = dataclasses.replace(events, voice={**events.voice, "room": room})
    if synth["timing"] == "acoustic":
        acfg = synth["acoustic_onset"]
        events = time_to_acoustic(events, acoustic_onsets(wave, int(synth["sample_rate"]), acfg), acfg["window_s"])
    take = generate_motion(skel, params, events, n_frames, fps, motion_timing(synth), take_rng(seed, number, 2))
    return params, wave, events, take


def _write_take(job: tuple) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """Synthesize take `number` and write its BVH and WAV into `out_dir`; its info.csv row and its
    style_params.json entry."""
    number, style, k, n_takes, n_held, style_params, synth, seed, fps, out_dir, skel = job
    sr = int(synth["sample_rate"])
    name = f"{number:03d}_{style}_{k}_x_1_0"
    params, wave, events, take = synthesize_take(skel, style_params, synth, seed, number, fps)
    n_frames = take.quats.shape[0]
    bvh = local_to_bvh(skel.names, skel.parents, skel.offsets, take.quats, take.positions, 1.0 / fps)
    write_bvh(Path(out_dir) / f"{name}.bvh", bvh)
    sf.write(Path(out_dir) / f"{name}.wav", wave, sr, subtype="PCM_16")
    validation = k >= n_takes - n_held
    row = {
        "audio_filename": f"{name}.wav",
        "audio_start_time": timecode(0.0, 30),
        "audio_end_time": timecode(wave.size / sr, 30),
        "audio_duration": timecode(wave.size / sr, 30),
        "anim_start_time": timecode(0.0, 60),
        "anim_end_time": timecode(n_frames / fps, 60),
        "anim_duration": timecode(n_frames / fps, 60),
        "style": style,
        "capture_session": 1,
        "anim_bvh": f"{name}.bvh",
        "validation": "TRUE" if validation else "FALSE",
    }
    entry = {
        "style": style,
        "take_index": k,
        "validation": validation,
        "frames": n_frames,
        "seconds": n_frames / fps,
        "params": params,
        "measured": take.measured,
        "strokes": {"hit_s": take.strokes[:, 0], "right": take.strokes[:, 1], "left": take.strokes[:, 2],
                    "amplitude": take.strokes[:, 3]},
        "stressed_onsets_s": events.onset[events.stress],
        "speech": events.to_dict(),
    }
    return name, row, _plain(entry)


def generate_corpus(out_dir: Path, synth: Mapping[str, Any], styles: Sequence[str], seed: int, fps: float) -> None:
    """Write the whole corpus into the (empty) folder `out_dir`."""
    table = style_table(synth, styles)
    n_takes = int(synth["takes_per_style"])
    n_held = int(synth["heldout_per_style"])
    if n_takes < 1 or not 0 <= n_held < n_takes:
        raise UserError("synth: need takes_per_style >= 1 and 0 <= heldout_per_style < takes_per_style, "
                        f"got {n_takes}, {n_held}")
    sr = int(synth["sample_rate"])
    motion = synth["motion"]
    rows, takes_json = [], {}
    plan = [(style, k) for style in styles for k in range(n_takes)]
    skel = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), float(motion["knee_reach"])))
    jobs = [(number, style, k, n_takes, n_held, table[style], synth, seed, fps, str(out_dir), skel)
            for number, (style, k) in enumerate(plan, start=1)]
    workers = worker_count(synth.get("workers", 1), "synth.workers", len(jobs))
    with contextlib.ExitStack() as stack:
        bar = stack.enter_context(tqdm(total=len(jobs), desc="synthesize", unit="take", disable=None))
        # every take draws from its own seeded streams, so the files do not depend on who wrote them
        done = stack.enter_context(results_in_order(_write_take, jobs, workers, "synth.workers"))
        for name, row, entry in done:
            rows.append(row)
            takes_json[name] = entry
            bar.update()
    pd.DataFrame(rows).to_csv(out_dir / "info.csv", index=False)
    meta = {
        "generator": "pipeline.data.synthetic",
        "seed": int(seed),
        "fps": fps,
        "sample_rate": sr,
        "units": {"length": "cm", "angle": "deg", "time": "s", "frequency": "Hz"},
        "stroke_lag_s": motion_timing(synth)["stroke_lag_s"],
        "timing": synth["timing"],
        "motion": dict(motion),
        "measured_definitions": {
            "hand_height": "mean world height of both wrists (RightHand, LeftHand)",
            "hand_spread": "mean distance between the wrists",
            "hand_radius": "mean horizontal distance of the wrists from the Hips",
            "sway": "mean horizontal speed of the Hips (cm/s)",
            "clock_rate": "mean rate of the background clock (sway, idle), which stops at hits and rests",
            "strokes_per_s": "beat strokes (hits) per second",
        },
        "styles": table,
        "takes": takes_json,
    }
    (out_dir / "style_params.json").write_text(json.dumps(_plain(meta), indent=1, sort_keys=True) + "\n")


def _container(cfg: DictConfig | Mapping[str, Any]) -> dict[str, Any]:
    return OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)  # type: ignore[return-value]


def run(cfg: DictConfig) -> Path:
    """Generate the corpus that `cfg` (params.yaml layout) describes into paths.synthetic, atomically."""
    if "synth" not in cfg or not cfg.synth or "styles" not in cfg.synth:
        raise UserError("params have no `synth` settings (compose conf/synth/ci.yaml into params.yaml)")
    synth = _container(cfg.synth)
    check_settings(synth)
    out = Path(cfg.paths.synthetic)
    styles = list(cfg.data.styles)
    fps = float(cfg.data.fps)
    with atomic_dir(out) as tmp:
        generate_corpus(tmp, synth, styles, int(cfg.seed), fps)
    log.info("wrote %d takes to %s", len(styles) * int(synth["takes_per_style"]), out)
    return out
