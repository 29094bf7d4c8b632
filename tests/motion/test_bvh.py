"""BVH reader/writer, Euler <-> quaternion conversion, resampling and CLI.

The independent reference is `bvhtoolbox` (a pure-Python parser from PyPI): every file we write must be
read identically by it, and we must read the real CMU files exactly as it does.
"""
from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pipeline.errors import UserError
from pipeline.motion.bvh import (
    BVH,
    bvh_to_local,
    euler_to_quat,
    format_values,
    local_to_bvh,
    parse_decimal_rows,
    read_bvh,
    resample,
    resample_times,
    source_rate,
    synthetic_bvh,
    write_bvh,
)

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # bvhtoolbox imports the deprecated pkg_resources
    import bvhtoolbox

ROOT = Path(__file__).resolve().parents[2]
CMU_FILES = ["01_01.bvh", "01_03.bvh"]
HALF_ULP_6 = 0.5e-6 * (1 + 1e-9)  # half a unit in the 6th decimal, with room for binary rounding


# ------------------------------------------------------------------------------------------- helpers


def rotation_angle_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle of the rotation taking qa to qb (w-first), in degrees; sign of the quaternion ignored."""
    qa, qb = np.broadcast_arrays(qa, qb)
    shape = qa.shape[:-1]
    ra = Rotation.from_quat(qa.reshape(-1, 4), scalar_first=True)
    rb = Rotation.from_quat(qb.reshape(-1, 4), scalar_first=True)
    # scipy's magnitude uses atan2, accurate near zero (2 arccos(dot) bottoms out at ~1e-6 degrees)
    return np.degrees((ra.inv() * rb).magnitude()).reshape(shape)


def toolbox_read(path: Path) -> dict:
    """Everything bvhtoolbox knows about a file, in our layout."""
    tree = bvhtoolbox.BvhTree(path.read_text())
    names = tree.get_joints_names()
    ends = {}
    for end in tree.search("End"):
        ends[names.index(end.parent.name)] = np.array([float(v) for v in end["OFFSET"]])
    return {
        "names": names,
        "parents": np.array([tree.joint_parent_index(n) for n in names]),
        "offsets": np.array([tree.joint_offset(n) for n in names]),
        "channels": [list(tree.joint_channels(n)) for n in names],
        "end_sites": ends,
        "frame_time": tree.frame_time,
        "n_frames": tree.nframes,
        "motion": np.array([[float(v) for v in fr] for fr in tree.frames], dtype=np.float64),
    }


def assert_same_skeleton(ours: BVH, ref: dict) -> None:
    assert ours.names == ref["names"]
    np.testing.assert_array_equal(ours.parents, ref["parents"])
    np.testing.assert_array_equal(ours.offsets, ref["offsets"])
    assert ours.channels == ref["channels"]
    assert set(ours.end_sites) == set(ref["end_sites"])
    for j, off in ref["end_sites"].items():
        np.testing.assert_array_equal(ours.end_sites[j], off)


@st.composite
def bvh_files(draw, max_joints: int = 7, max_frames: int = 6, rounded: bool = True) -> BVH:
    """Random valid BVHs: depth-first hierarchies, any channel lists (positions anywhere, any Euler order)."""
    n_joints = draw(st.integers(1, max_joints))
    parents = [-1]
    path = [0]  # the current root-to-leaf path: a new joint's parent must lie on it (depth-first order)
    for j in range(1, n_joints):
        k = draw(st.integers(0, len(path) - 1))
        parents.append(path[k])
        path = path[: k + 1] + [j]
    channels = []
    for _ in range(n_joints):
        pos = draw(st.lists(st.sampled_from("XYZ"), unique=True, max_size=3))
        rot = draw(st.lists(st.sampled_from("XYZ"), unique=True, max_size=3))
        chans = [f"{a}position" for a in pos] + [f"{a}rotation" for a in rot]
        channels.append(draw(st.permutations(chans)))
    has_child = set(parents[1:])
    end_sites_at = [j for j in range(n_joints) if j not in has_child and draw(st.booleans())]
    seed = draw(st.integers(0, 2**32 - 1))
    n_frames = draw(st.integers(0, max_frames))
    frame_time = draw(st.sampled_from([1 / 30, 1 / 60, 1 / 120, 0.0083333, 0.04, 1 / 24]))
    rng = np.random.default_rng(seed)
    n_ch = sum(len(c) for c in channels)
    motion = rng.uniform(-400, 400, (n_frames, n_ch)) * rng.choice([1e-3, 1, 3], (n_frames, n_ch))
    offsets = rng.normal(0, 20, (n_joints, 3))
    ends = {j: rng.normal(0, 5, 3) for j in end_sites_at}
    if rounded:
        motion, offsets = np.round(motion, 6), np.round(offsets, 6)
        ends = {j: np.round(v, 6) for j, v in ends.items()}
    names = [f"j{j}_{draw(st.sampled_from(['Hips', 'LeftArm', 'R_Hand', 'x']))}" for j in range(n_joints)]
    return BVH(names, np.array(parents), offsets, channels, ends, frame_time, motion)


def small_text() -> str:
    """A small, valid, hand-written file: mixed orders, position channels off the root, an End Site."""
    return (
        "HIERARCHY\n"
        "ROOT Hips\n{\n"
        "\tOFFSET 0 0 0\n"
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "\tJOINT Spine\n\t{\n"
        "\t\tOFFSET 0 10 0\n"
        "\t\tCHANNELS 4 Yposition Xrotation Yrotation Zrotation\n"
        "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 5 0\n\t\t}\n"
        "\t}\n"
        "\tJOINT Leg\n\t{\n"
        "\t\tOFFSET 3 -2 0\n"
        "\t\tCHANNELS 3 Yrotation Zrotation Xrotation\n"
        "\t}\n"
        "}\n"
        "MOTION\n"
        "Frames: 3\n"
        "Frame Time: .0083333\n"
        "1 90 2 10 20 30 11 40 50 60 7 8 9\n"
        "1.5 91 2.5 11 21 31 11.5 41 51 61 7.5 8.5 9.5\n"
        "2 92 3 12 22 32 12 42 52 62 8 9 10\n"
    )


# -------------------------------------------------------------------------------------- read / write


def test_reads_hand_written_file(tmp_path):
    path = tmp_path / "small.bvh"
    path.write_text(small_text())
    b = read_bvh(path)
    assert b.names == ["Hips", "Spine", "Leg"]
    np.testing.assert_array_equal(b.parents, [-1, 0, 0])
    np.testing.assert_array_equal(b.offsets, [[0, 0, 0], [0, 10, 0], [3, -2, 0]])
    assert b.channels[1] == ["Yposition", "Xrotation", "Yrotation", "Zrotation"]
    assert list(b.end_sites) == [1]
    np.testing.assert_array_equal(b.end_sites[1], [0, 5, 0])
    assert b.frame_time == 0.0083333
    assert b.motion.shape == (3, 13)
    np.testing.assert_array_equal(b.motion[1, :3], [1.5, 91, 2.5])


@pytest.mark.parametrize(
    "variant",
    ["crlf", "spaces", "tabs_between_values", "no_final_newline", "blank_lines", "lowercase_site", "brace_on_line",
     "bom", "signs_and_bare_dots"],
)
def test_reads_formatting_variants(tmp_path, variant):
    text = small_text()
    if variant == "crlf":
        text = text.replace("\n", "\r\n")
    elif variant == "spaces":
        text = text.replace("\t", "    ").replace(" 90 ", "   90  ")
    elif variant == "tabs_between_values":
        head, body = text.split("Frame Time: .0083333\n")
        text = head + "Frame Time:\t.0083333\n" + body.replace(" ", "\t")
    elif variant == "no_final_newline":
        text = text.rstrip("\n")
    elif variant == "blank_lines":
        text = text.replace("MOTION\n", "\nMOTION\n\n").replace("\tJOINT Leg", "\n\tJOINT Leg")
    elif variant == "lowercase_site":
        text = text.replace("End Site", "End site")
    elif variant == "bom":
        text = "\ufeff" + text
    elif variant == "signs_and_bare_dots":
        text = text.replace(" 90 ", " +90. ").replace("1.5 91", "1.50 +091").replace(" 8.5 ", " 008.500 ")
    elif variant == "brace_on_line":
        text = text.replace("ROOT Hips\n{", "ROOT Hips {").replace("Leg\n\t{", "Leg {")
    ref = tmp_path / "ref.bvh"
    ref.write_text(small_text())
    path = tmp_path / "variant.bvh"
    path.write_bytes(text.encode())
    a, b = read_bvh(ref), read_bvh(path)
    assert a.names == b.names and a.channels == b.channels and a.frame_time == b.frame_time
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_array_equal(a.offsets, b.offsets)
    np.testing.assert_array_equal(a.motion, b.motion)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bvh=bvh_files())
def test_write_read_round_trip_is_exact_at_printed_precision(tmp_path, bvh):
    path = tmp_path / "rt.bvh"
    write_bvh(path, bvh)
    back = read_bvh(path)
    assert back.names == bvh.names
    assert back.channels == bvh.channels
    np.testing.assert_array_equal(back.parents, bvh.parents)
    np.testing.assert_array_equal(back.offsets, bvh.offsets)
    assert set(back.end_sites) == set(bvh.end_sites)
    for j in bvh.end_sites:
        np.testing.assert_array_equal(back.end_sites[j], bvh.end_sites[j])
    assert abs(back.frame_time - bvh.frame_time) < 1e-10
    assert back.motion.shape == bvh.motion.shape
    np.testing.assert_array_equal(back.motion, bvh.motion)  # values were already at 6 decimals


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bvh=bvh_files(rounded=False), precision=st.integers(0, 9))
def test_round_trip_error_is_at_most_half_a_printed_unit(tmp_path, bvh, precision):
    path = tmp_path / "rt.bvh"
    write_bvh(path, bvh, precision=precision)
    back = read_bvh(path)
    tol = 0.5 * 10.0**-precision * (1 + 1e-9) + 1e-12 * np.abs(bvh.motion)
    assert np.all(np.abs(back.motion - bvh.motion) <= tol)
    # writing what we read reproduces the file byte for byte
    again = tmp_path / "again.bvh"
    write_bvh(again, back, precision=precision)
    assert again.read_bytes() == path.read_bytes()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bvh=bvh_files(max_frames=4))
def test_bvhtoolbox_reads_our_files_identically(tmp_path, bvh):
    path = tmp_path / "ours.bvh"
    write_bvh(path, bvh)
    ref = toolbox_read(path)
    assert_same_skeleton(bvh, ref)
    assert ref["n_frames"] == bvh.n_frames
    assert abs(ref["frame_time"] - bvh.frame_time) < 1e-10
    if bvh.n_frames and bvh.motion.shape[1]:
        np.testing.assert_array_equal(ref["motion"], bvh.motion)


def test_format_values_matches_printf():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 100, (50, 17)) * rng.choice([1e-4, 1, 1e3, 1e7], (50, 17))
    x[0, :6] = [0.0, 1.0, -1.0, 999.9999996, -0.0000004, 123456789.25]
    x[1, :3] = [1e16, -3e17, 5e-7]  # beyond the integer fast path: printf fallback
    for precision in range(0, 10):
        ours = format_values(x, precision).decode().split("\n")
        for row, line in zip(x, ours):
            ref = [f"%.{precision}f" % v for v in row]
            ref = [r[1:] if r.startswith("-") and float(r) == 0 else r for r in ref]  # we print -0 as 0
            assert line.split(" ") == ref
    assert format_values(np.zeros((2, 0))) == b"\n\n"


def test_format_values_fast_path_equals_printf_exactly():
    # values on a 1e-3 grid have no half-way ties, so rounding cannot differ from printf's
    x = np.random.default_rng(4).integers(-10**7, 10**7, (200, 30)) / 1000.0
    assert format_values(x, 6).decode() == "".join(" ".join("%.6f" % v for v in r) + "\n" for r in x)


# <= 15 digits
PLAIN_DECIMAL = st.from_regex(r"\A[+-]?[0-9]{1,8}(\.[0-9]{0,7})?\Z") | st.from_regex(r"\A[+-]?\.[0-9]{1,9}\Z")


@settings(max_examples=150, deadline=None)
@given(
    rows=st.integers(1, 4).flatmap(
        lambda c: st.lists(st.lists(PLAIN_DECIMAL, min_size=c, max_size=c), min_size=1, max_size=5)),
    sep=st.sampled_from([" ", "  ", "\t", " \t "]),
    eol=st.sampled_from(["\n", "\r\n", " \n", "\n\n"]),
    final=st.booleans(),
)
def test_fast_number_parser_agrees_with_float(rows, sep, eol, final):
    text = eol.join(sep.join(r) for r in rows) + (eol if final else "")
    got = parse_decimal_rows(text.encode(), len(rows[0]))
    want = np.array([[float(v) for v in r] for r in rows])
    assert got is not None
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))  # -0 stays -0, as float() reads it


@pytest.mark.parametrize(
    "text",
    ["1e5 1 2", "nan 1 2", "- 1 2", ". 1 2", "-. 1 2", "1.2.3 1 2", "--1 1 2", "1- 1 2", "0x10 1 2", "1 2",
     "1 2 3 4", "1234567890123456 1 2", "0.00000000000000000000001 1 2", "1 2 3\n4 5"],
)
def test_fast_number_parser_declines_what_it_cannot_read_exactly(text):
    assert parse_decimal_rows(text.encode(), 3) is None


def test_reader_falls_back_for_exponents(tmp_path):
    path = tmp_path / "exp.bvh"
    path.write_text(small_text().replace(" 41 ", " 4.1E1 ").replace(" 50 ", " 5e+1 "))
    b = read_bvh(path)
    assert b.motion[1, 7] == 41.0 and b.motion[0, 8] == 50.0


def test_written_file_layout(tmp_path):
    rng = np.random.default_rng(0)
    quats = Rotation.random(4 * 3, random_state=1).as_quat(scalar_first=True).reshape(4, 3, 4)
    pos = rng.normal(0, 10, (4, 3, 3))
    b = local_to_bvh(["Hips", "Spine", "Head"], np.array([-1, 0, 1]), rng.normal(0, 10, (3, 3)), quats, pos, 1 / 60,
                     end_sites={2: np.array([0, 5.0, 0])})
    path = tmp_path / "layout.bvh"
    write_bvh(path, b)
    lines = path.read_text().split("\n")
    assert lines[0] == "HIERARCHY" and lines[1] == "ROOT Hips" and lines[2] == "{"
    assert lines[4] == "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
    assert lines[5] == "\tJOINT Spine" and lines[8] == "\t\tCHANNELS 3 Zrotation Yrotation Xrotation"
    assert "\t\t\tEnd Site" in lines
    i = lines.index("MOTION")
    assert lines[i + 1] == "Frames: 4"
    assert lines[i + 2].startswith("Frame Time: 0.01666")
    assert len(lines[i + 3].split(" ")) == 6 + 3 + 3
    assert not any(line != line.rstrip() for line in lines)


def test_write_is_atomic_on_bad_data(tmp_path):
    b = synthetic_bvh(5, 10)
    b.motion[3, 4] = np.nan
    with pytest.raises(ValueError):
        write_bvh(tmp_path / "out.bvh", b)
    assert list(tmp_path.iterdir()) == []


def test_writer_rejects_non_depth_first_order():
    bad = BVH(["a", "b", "c", "d"], np.array([-1, 0, 0, 1]), np.zeros((4, 3)), [[], [], [], []], {}, 1 / 60,
              np.zeros((1, 0)))
    with pytest.raises(ValueError, match="depth-first"):
        write_bvh(Path("/nonexistent/never.bvh"), bad)


# ---------------------------------------------------------------------------------------- real files


@pytest.fixture(scope="module", params=CMU_FILES)
def cmu(request, realdata_dir):
    path = realdata_dir / "bvh" / "cmu_cgspeed" / request.param
    return path, read_bvh(path), toolbox_read(path)


def test_real_cmu_file_matches_bvhtoolbox(cmu):
    path, ours, ref = cmu
    assert len(ours.names) == 31
    assert ours.frame_time == 0.0083333 and round(source_rate(ours.frame_time)) == 120
    assert_same_skeleton(ours, ref)
    assert ours.n_frames == ref["n_frames"] == ref["motion"].shape[0]
    np.testing.assert_array_equal(ours.motion, ref["motion"])


def test_real_cmu_file_written_back_reads_identically(cmu, tmp_path):
    path, ours, _ = cmu
    out = tmp_path / path.name
    write_bvh(out, ours)
    ref = toolbox_read(out)
    assert_same_skeleton(ours, ref)
    assert ref["frame_time"] == ours.frame_time
    assert np.abs(ref["motion"] - ours.motion).max() <= HALF_ULP_6
    back = read_bvh(out)
    np.testing.assert_array_equal(back.motion, ref["motion"])


# ----------------------------------------------------------------------------------- malformed input


def _mutate(kind: str) -> str:
    t = small_text()
    lines = t.split("\n")
    if kind == "truncated":
        return "\n".join(lines[:-2]) + "\n"
    if kind == "truncated_mid_line":
        return t[:-12]
    if kind == "channel_count":
        return t.replace("1.5 91 2.5 11 21 31 11.5 41 51 61 7.5 8.5 9.5", "1.5 91 2.5 11 21 31 11.5 41 51 61 7.5 8.5")
    if kind == "extra_value":
        return t.replace("8 9 10\n", "8 9 10 11\n")
    if kind == "nan":
        return t.replace(" 41 ", " nan ")
    if kind == "inf":
        return t.replace(" 41 ", " -inf ")
    if kind == "bad_number":
        return t.replace(" 41 ", " 4.1.3 ")
    if kind == "frame_count_more":
        return t.replace("Frames: 3", "Frames: 2")
    if kind == "frame_count_word":
        return t.replace("Frames: 3", "Frames: three")
    if kind == "no_hierarchy":
        return t.replace("HIERARCHY\n", "")
    if kind == "no_motion":
        return t.split("MOTION")[0]
    if kind == "no_frame_time":
        return t.replace("Frame Time: .0083333\n", "")
    if kind == "zero_frame_time":
        return t.replace(".0083333", "0")
    if kind == "declared_channels":
        return t.replace("CHANNELS 3 Yrotation", "CHANNELS 4 Yrotation")
    if kind == "unknown_channel":
        return t.replace("Zrotation Xrotation Yrotation", "Zrotation Wrotation Yrotation")
    if kind == "bad_offset":
        return t.replace("OFFSET 3 -2 0", "OFFSET 3 -2 zero")
    if kind == "short_offset":
        return t.replace("OFFSET 3 -2 0", "OFFSET 3 -2")
    if kind == "unbalanced":
        return t.replace("\t}\n}\nMOTION", "\t}\nMOTION")
    if kind == "duplicate_name":
        return t.replace("JOINT Leg", "JOINT Spine")
    if kind == "binary":
        return "\x00\x01garbage"
    if kind == "empty":
        return ""
    raise AssertionError(kind)


MALFORMED = {
    "truncated": "truncated motion",
    "truncated_mid_line": "line 26",
    "channel_count": "line 25: frame 1 has 12 values",
    "extra_value": "line 26: frame 2 has 14 values",
    "nan": "line 25: non-finite value 'nan'",
    "inf": "line 25: non-finite value '-inf'",
    "bad_number": "line 25: bad number '4.1.3'",
    "frame_count_more": "frame count mismatch",
    "frame_count_word": "bad frame count 'three'",
    "no_hierarchy": "missing HIERARCHY",
    "no_motion": "missing MOTION",
    "no_frame_time": "Frame Time",
    "zero_frame_time": "frame time must be positive",
    "declared_channels": "declares 4 channels",
    "unknown_channel": "unknown channel 'Wrotation'",
    "bad_offset": "line 17: bad number 'zero'",
    "short_offset": "line 18: bad number 'CHANNELS'",
    "unbalanced": "unexpected end of HIERARCHY",
    "duplicate_name": "duplicate joint name 'Spine'",
    "binary": "missing HIERARCHY",
    "empty": "missing HIERARCHY",
}


@pytest.mark.parametrize("kind", sorted(MALFORMED))
def test_malformed_input_is_a_user_error_naming_file_and_problem(tmp_path, kind):
    path = tmp_path / f"bad_{kind}.bvh"
    path.write_text(_mutate(kind))
    with pytest.raises(UserError) as err:
        read_bvh(path)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(str(path) + ": ")
    assert MALFORMED[kind] in message, message


def test_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="file not found"):
        read_bvh(tmp_path / "nope.bvh")


def test_latin1_joint_names(tmp_path):
    path = tmp_path / "latin.bvh"
    path.write_bytes(small_text().replace("Spine", "Rücken").encode("latin-1"))
    assert read_bvh(path).names[1] == "Rücken"


# ------------------------------------------------------------------------------- local quaternions


def _axis_matrix(axis: str, deg: np.ndarray) -> np.ndarray:
    """Hand-written elementary rotation matrices (independent of scipy's Euler code)."""
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    m = {
        "X": [[o, z, z], [z, c, -s], [z, s, c]],
        "Y": [[c, z, s], [z, o, z], [-s, z, c]],
        "Z": [[c, -s, z], [s, c, z], [z, z, o]],
    }[axis]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "YXZ", "ZXY", "XZY", "YZX"])
def test_euler_convention_is_intrinsic_in_written_order(tmp_path, order):
    # channels "A B C" with values a b c mean R = R_A(a) R_B(b) R_C(c)
    text = small_text().replace("Yrotation Zrotation Xrotation", " ".join(f"{a}rotation" for a in order))
    path = tmp_path / "conv.bvh"
    path.write_text(text)
    b = read_bvh(path)
    quats, _ = bvh_to_local(b)
    angles = b.motion[:, 10:13]
    expected = (_axis_matrix(order[0], angles[:, 0]) @ _axis_matrix(order[1], angles[:, 1])
                @ _axis_matrix(order[2], angles[:, 2]))
    got = Rotation.from_quat(quats[:, 2], scalar_first=True).as_matrix()
    np.testing.assert_allclose(got, expected, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(order=st.lists(st.sampled_from("XYZ"), unique=True, min_size=1, max_size=3).map("".join),
       seed=st.integers(0, 2**32 - 1))
def test_euler_to_quat_matches_scipy(order, seed):
    angles = np.random.default_rng(seed).uniform(-720, 720, (7, 5, len(order)))
    want = Rotation.from_euler(order, angles.reshape(-1, len(order)), degrees=True).as_quat(scalar_first=True)
    got = euler_to_quat(angles, order)
    assert got.shape == (7, 5, 4)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-14)
    assert rotation_angle_deg(got.reshape(-1, 4), want).max() < 1e-9


def test_local_positions_are_offsets_unless_channelled(tmp_path):
    path = tmp_path / "small.bvh"
    path.write_text(small_text())
    b = read_bvh(path)
    _, pos = bvh_to_local(b)
    np.testing.assert_array_equal(pos[:, 0], b.motion[:, :3])  # root: all three channels
    np.testing.assert_array_equal(pos[:, 1, [0, 2]], np.zeros((3, 2)))  # Spine: X, Z from OFFSET
    np.testing.assert_array_equal(pos[:, 1, 1], b.motion[:, 6])  # Spine: Yposition replaces OFFSET y
    np.testing.assert_array_equal(pos[:, 2], np.tile([3.0, -2.0, 0.0], (3, 1)))  # Leg: no positions
    # a joint with only two rotation axes rotates about exactly those
    b.channels[1] = ["Yposition", "Xrotation", "Yrotation", "Zposition"]
    quats, pos = bvh_to_local(b)
    expected = Rotation.from_euler("XY", b.motion[:, 7:9], degrees=True).as_quat(scalar_first=True)
    np.testing.assert_allclose(np.abs(np.sum(quats[:, 1] * expected, axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_array_equal(pos[:, 1, 2], b.motion[:, 9])


@settings(max_examples=40, deadline=None)
@given(bvh=bvh_files(), order=st.sampled_from(["ZYX", "XYZ", "YZX", "ZXY"]))
def test_local_to_bvh_reproduces_rotations_and_positions(bvh, order):
    quats, pos = bvh_to_local(bvh)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=-1), 1.0, atol=1e-12)
    J = len(bvh.names)
    rebuilt = local_to_bvh(bvh.names, bvh.parents, bvh.offsets, quats, pos, bvh.frame_time, order=order,
                           position_joints=range(J), end_sites=bvh.end_sites)
    assert rebuilt.channels[0] == ["Xposition", "Yposition", "Zposition"] + [f"{a}rotation" for a in order]
    q2, p2 = bvh_to_local(rebuilt)
    assert np.all(rotation_angle_deg(quats, q2) < 1e-7)
    np.testing.assert_allclose(p2, pos, atol=1e-12)
    assert rebuilt.frame_time == bvh.frame_time and set(rebuilt.end_sites) == set(bvh.end_sites)


def test_local_to_bvh_default_layout_is_zeggs():
    quats = Rotation.random(6, random_state=0).as_quat(scalar_first=True).reshape(3, 2, 4)
    b = local_to_bvh(["Hips", "Spine"], np.array([-1, 0]), np.zeros((2, 3)), quats, np.ones((3, 2, 3)), 1 / 60)
    assert b.channels == [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"],
                          ["Zrotation", "Yrotation", "Xrotation"]]
    assert b.motion.shape == (3, 9)
    with pytest.raises(ValueError):
        local_to_bvh(["Hips", "Spine"], np.array([-1, 0]), np.zeros((2, 3)), quats, np.ones((3, 2, 3)), 1 / 60,
                     order="ZYZ")


# -------------------------------------------------------------------------------------- resampling


def test_resample_real_120_to_60_keeps_every_second_frame(realdata_dir, tmp_path):
    src = read_bvh(realdata_dir / "bvh" / "cmu_cgspeed" / "01_01.bvh")
    out = resample(src, 60)
    assert out.n_frames == (src.n_frames - 1) // 2 + 1
    assert out.channels == src.channels and out.names == src.names
    path = tmp_path / "60.bvh"
    write_bvh(path, out)
    back = read_bvh(path)
    assert abs(back.frame_time - 1 / 60) < 1e-10
    q_src, p_src = bvh_to_local(src)
    q_out, p_out = bvh_to_local(back)
    # 6 printed decimals of each Euler angle: at most ~3 * 0.5e-6 degrees of rotation
    assert rotation_angle_deg(q_src[::2], q_out).max() < 2e-6
    assert np.abs(p_src[::2] - p_out).max() <= HALF_ULP_6


def _constant_velocity_take(fps: float, n_frames: int, order: str):
    """A joint turning at a constant angular velocity about a tilted axis, from a tilted start pose."""
    axis = np.array([0.3, 0.8, -0.5]) / np.linalg.norm([0.3, 0.8, -0.5])
    omega = 170.0  # deg/s; crosses the +-180 degree Euler wrap several times
    start = Rotation.from_euler("XYZ", [20, -35, 50], degrees=True)

    def at(t):
        return start * Rotation.from_rotvec(np.radians(omega) * np.asarray(t)[:, None] * axis)

    times = np.arange(n_frames) / fps
    euler = at(times).as_euler(order, degrees=True)
    root_pos = np.stack([10 * times, 90 + 0 * times, -3 * times], axis=1)  # linear: exact under lerp
    channels = [["Xposition", "Yposition", "Zposition"] + [f"{a}rotation" for a in order]]
    bvh = BVH(["Hips"], np.array([-1]), np.zeros((1, 3)), channels, {}, 1 / fps, np.concatenate([root_pos, euler], 1))
    return bvh, at


def test_resample_constant_angular_velocity_is_exact_at_non_integer_ratio():
    bvh, at = _constant_velocity_take(30.0, 91, "YXZ")
    out = resample(bvh, 47.0)
    duration = 90 / 30.0
    assert out.n_frames == int(np.floor(duration * 47.0 + 1e-9)) + 1 == 142
    assert abs(out.frame_time - 1 / 47) < 1e-15
    assert out.channels == bvh.channels  # output Euler in the joint's own order
    t = np.arange(out.n_frames) / 47.0
    want = at(t).as_quat(scalar_first=True)
    got, pos = bvh_to_local(out)
    assert rotation_angle_deg(got[:, 0], want).max() < 1e-8
    np.testing.assert_allclose(pos[:, 0], np.stack([10 * t, 90 + 0 * t, -3 * t], 1), atol=1e-9)
    # the test can tell: interpolating the Euler angles linearly misses by whole degrees
    s = t * 30.0
    i0 = np.minimum(np.floor(s).astype(int), bvh.n_frames - 2)
    w = (s - i0)[:, None]
    lin = bvh.motion[i0, 3:] * (1 - w) + bvh.motion[i0 + 1, 3:] * w
    lin_q = Rotation.from_euler("YXZ", lin, degrees=True).as_quat(scalar_first=True)
    assert rotation_angle_deg(lin_q, want).max() > 1.0


def test_resample_same_rate_is_identity_and_times_are_documented():
    bvh = synthetic_bvh(6, 40, seed=2, fps=60.0)
    same = resample(bvh, 60.0)
    q0, p0 = bvh_to_local(bvh)
    q1, p1 = bvh_to_local(same)
    assert rotation_angle_deg(q0, q1).max() < 1e-8
    np.testing.assert_allclose(p0, p1, atol=1e-12)
    np.testing.assert_allclose(resample_times(5, 120.0, 50.0), [0, 2.4])
    assert len(resample_times(1, 30.0, 60.0)) == 1 and len(resample_times(0, 30.0, 60.0)) == 0
    assert resample(bvh, 0.9 * 60).n_frames == int(np.floor(39 * 0.9 + 1e-9)) + 1
    with pytest.raises(UserError):
        resample(bvh, 0.0)


# --------------------------------------------------------------------------------------------- CLI


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipeline.commands.bvh", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def test_cli_round_trip_and_resample(tmp_path):
    src = synthetic_bvh(8, 25, seed=1, fps=120.0)
    inp = tmp_path / "in.bvh"
    write_bvh(inp, src)
    out = tmp_path / "out.bvh"
    res = _cli(f"input={inp}", f"output={out}")
    assert res.returncode == 0, res.stderr
    assert out.read_bytes() == inp.read_bytes()
    out60 = tmp_path / "out60.bvh"
    res = _cli(f"input={inp}", f"output={out60}", "fps=60")
    assert res.returncode == 0, res.stderr
    b = read_bvh(out60)
    assert b.n_frames == 13 and abs(b.frame_time - 1 / 60) < 1e-10


def test_cli_bad_input_one_line_exit_2_no_output(tmp_path):
    inp = tmp_path / "bad.bvh"
    inp.write_text(_mutate("nan"))
    out = tmp_path / "out" / "out.bvh"
    res = _cli(f"input={inp}", f"output={out}")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "bad.bvh" in lines[0] and "non-finite" in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists()
    assert not out.parent.exists() or list(out.parent.iterdir()) == []


def test_written_euler_curves_are_continuous():
    # a steady turn through +-180 degrees: principal-range Euler angles would jump by 360
    t = np.arange(100) / 60.0
    axis = np.array([0.1, 0.15, 0.98]) / np.linalg.norm([0.1, 0.15, 0.98])  # mostly Z: far from gimbal lock
    rot = Rotation.from_rotvec(np.radians(400.0) * t[:, None] * axis)
    assert np.abs(np.diff(rot.as_euler("ZYX", degrees=True), axis=0)).max() > 300  # principal angles wrap
    quats = rot.as_quat(scalar_first=True)[:, None]
    b = local_to_bvh(["Hips"], np.array([-1]), np.zeros((1, 3)), quats, np.zeros((100, 1, 3)), 1 / 60)
    assert np.abs(np.diff(b.motion[:, 3:], axis=0)).max() < 30.0
    q, _ = bvh_to_local(b)
    assert rotation_angle_deg(q, quats).max() < 1e-7


def test_resample_single_axis_joint_takes_the_short_way():
    channels = [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"], ["Yrotation"]]
    motion = np.array([[0, 0, 0, 0, 0, 0, 170.0], [0, 0, 0, 0, 0, 0, -170.0], [0, 0, 0, 0, 0, 0, -150.0]])
    b = BVH(["Hips", "Head"], np.array([-1, 0]), np.zeros((2, 3)), channels, {}, 1 / 30, motion)
    out = resample(b, 60)
    assert out.n_frames == 5
    np.testing.assert_allclose(np.mod(out.motion[:, 6], 360), [170, 180, 190, 200, 210])
