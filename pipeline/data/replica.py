"""A replica of the ZEGGS release from the synthetic generator, for tests and for trying the real-data path.

`python -m pipeline.data.replica OUT [--unzipped] [key=value ...]` writes into OUT the release's layout:
the split archive `Zeggs_data.zip` + `.z01` + `.z02` (Info-ZIP `zip -s`) whose `clean/` folder holds every
take of the release, `NNN_Style_K_x_1_0.bvh/.wav` and the mirrored `NNN_Style_K_mirror_x_1_0.bvh`, and
`info.csv` beside it in the release's 16 columns (each take and then its mirrored row, per capture session).
With `--unzipped` it writes `clean/` itself instead of the archive (the layout of `data=zeggs_clean`).

The take list is the project's own (`zeggs_takes.csv`); settings are `data.replica` of conf/data/zeggs.yaml
with the synthetic generator's `synth` (Hydra overrides accepted). The two capture sessions have their own
calibrations: session 2's bones are session 1's scaled so that the longest differs by
`data.replica.session_offset_cm`, as the release's statistics imply. Takes are a few seconds long.
"""
from __future__ import annotations

import argparse
import logging
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
import soundfile as sf
from omegaconf import OmegaConf
from tqdm import tqdm

from pipeline.cli import entry_point
from pipeline.config import compose
from pipeline.data.options import check_data_numbers
from pipeline.data.synthetic import check_settings, style_table, synthesize_take, timecode
from pipeline.data.zeggs_skeleton import standing_hips_height, zeggs_skeleton
from pipeline.errors import UserError
from pipeline.io import atomic_dir, check_writable
from pipeline.motion.bvh import local_to_bvh, write_bvh
from pipeline.motion.mirror import mirror
from pipeline.motion.skeleton import Skeleton

log = logging.getLogger(__name__)

TAKES_CSV = Path(__file__).with_name("zeggs_takes.csv")
INFO_COLUMNS = ["audio_filename", "audio_start_time", "audio_end_time", "audio_duration", "audio_clap_time",
                "anim_fbx_file", "anim_start_time", "anim_end_time", "anim_duration", "anim_clap_time", "style",
                "capture_session", "acting_start_time", "acting_end_time", "anim_bvh", "validation"]
ARCHIVE = "Zeggs_data.zip"
PARTS = 3  # .z01, .z02 and .zip, as released
_TAKE_GAP_S = 60.0   # clock time between takes in the replica's timecodes
_DAY_START_S = 9 * 3600.0


def release_takes() -> pd.DataFrame:
    """The release's 67 takes: take (NNN_Style_K), style, capture_session, validation (TRUE/FALSE)."""
    return pd.read_csv(TAKES_CSV, comment="#", dtype=str, keep_default_na=False)


def session_skeleton(base: Skeleton, offset_cm: float) -> Skeleton:
    """`base` with every bone scaled so that the longest one is `offset_cm` longer (another calibration)."""
    lengths = np.linalg.norm(base.offsets[1:], axis=1)
    scale = 1.0 + offset_cm / lengths.max()
    offsets = base.offsets.copy()
    offsets[1:] *= scale  # the root's offset is its rest position, not a bone
    return Skeleton(base.names, base.parents, offsets)


def _info_row(take: Mapping[str, Any], bvh_name: str, frames: int, samples: int, sr: int, fps: float,
              start_s: float) -> dict[str, Any]:
    seconds, audio_seconds = frames / fps, samples / sr
    return {"audio_filename": f"{take['take']}.wav", "audio_start_time": timecode(start_s, 30),
            "audio_end_time": timecode(start_s + audio_seconds, 30), "audio_duration": timecode(audio_seconds, 30),
            "audio_clap_time": "", "anim_fbx_file": f"replica_{take['take']}.fbx",
            "anim_start_time": timecode(start_s, 60), "anim_end_time": timecode(start_s + seconds, 60),
            "anim_duration": timecode(seconds, 60), "anim_clap_time": timecode(start_s, 60), "style": take["style"],
            "capture_session": take["capture_session"], "acting_start_time": timecode(start_s, 60),
            "acting_end_time": timecode(start_s + seconds, 60), "anim_bvh": bvh_name,
            "validation": take["validation"]}


def write_clean(clean: Path, cfg: Mapping[str, Any]) -> pd.DataFrame:
    """Write every take (and its mirror take) into `clean/`; the release-format info.csv table."""
    synth, replica = cfg["synth"], cfg["data"]["replica"]
    check_settings(synth)
    synth = {**synth, "take_seconds": list(replica["take_seconds"])}
    fps, sr, seed = float(cfg["data"]["fps"]), int(synth["sample_rate"]), int(cfg["seed"])
    takes = release_takes()
    table = style_table(synth, sorted(set(takes["style"])))
    base = zeggs_skeleton(standing_hips_height(zeggs_skeleton(), float(synth["motion"]["knee_reach"])))
    sessions = {"1": base, "2": session_skeleton(base, float(replica["session_offset_cm"]))}
    plain, mirrored = {s: [] for s in sessions}, {s: [] for s in sessions}
    clock = {s: _DAY_START_S for s in sessions}
    for row in tqdm(takes.to_dict("records"), desc="replica", unit="take", disable=None):
        session = str(row["capture_session"])
        if session not in sessions:
            raise UserError(f"take {row['take']}: unknown capture session {session!r}", TAKES_CSV)
        skel = sessions[session]
        number = int(row["take"].split("_")[0])
        _, wave, _, take = synthesize_take(skel, table[row["style"]], synth, seed, number, fps)
        frames = take.quats.shape[0]
        name = f"{row['take']}_x_1_0"
        write_bvh(clean / f"{name}.bvh", local_to_bvh(skel.names, skel.parents, skel.offsets, take.quats,
                                                       take.positions, 1.0 / fps))
        # The release's mirror takes keep the take's skeleton (its offsets) and mirror the motion.
        mq, mp = mirror(take.quats, take.positions, skel.names)
        write_bvh(clean / f"{row['take']}_mirror_x_1_0.bvh",
                  local_to_bvh(skel.names, skel.parents, skel.offsets, mq, mp, 1.0 / fps))
        sf.write(clean / f"{name}.wav", wave, sr, subtype="PCM_16")
        start = clock[session]
        plain[session].append(_info_row(row, f"{row['take']}.bvh", frames, wave.size, sr, fps, start))
        mirrored[session].append(_info_row(row, f"{row['take']}_mirror.bvh", frames, wave.size, sr, fps, start))
        clock[session] = start + frames / fps + _TAKE_GAP_S
    rows = [r for s in sessions for r in plain[s] + mirrored[s]]
    return pd.DataFrame(rows, columns=INFO_COLUMNS)


def split_archive(folder: Path, member: str, archive: Path, parts: int) -> None:
    """Archive `folder/member` as `archive` split by Info-ZIP into exactly `parts` files."""
    if shutil.which("zip") is None:
        raise UserError("Info-ZIP `zip` is needed to write the split archive (apt-get install zip), "
                        "or pass --unzipped")
    archive = archive.resolve()
    whole = archive.with_name("whole.zip")
    subprocess.run(["zip", "-q", "-r", "-X", str(whole), member], cwd=folder, check=True)
    # zip -s cuts parts of this size: the whole archive over (parts - 0.5) gives exactly `parts` files
    size_k = math.ceil(whole.stat().st_size / (parts - 0.5) / 1024)
    subprocess.run(["zip", "-q", "-s", f"{size_k}k", str(whole), "--out", str(archive)], check=True)
    whole.unlink()
    found = sorted(p.name for p in archive.parent.glob(f"{archive.stem}.*"))
    if len(found) != parts:
        raise UserError(f"zip wrote {len(found)} parts, not {parts}: {', '.join(found)}", archive)


def write_replica(out: str | Path, cfg: Mapping[str, Any], zipped: bool) -> Path:
    """Write the replica into `out` (a new or empty folder, filled atomically); the folder."""
    out = Path(out)
    check_writable(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        # it may hold the real release: never replace a folder that is not empty
        raise UserError("exists and is not empty: write the replica into a new or empty folder", out)
    with atomic_dir(out) as tmp, tempfile.TemporaryDirectory(dir=tmp.parent) as work:
        clean = (Path(work) if zipped else tmp) / "clean"
        clean.mkdir()
        info = write_clean(clean, cfg)
        info.to_csv(tmp / "info.csv", index=False)
        if zipped:
            split_archive(Path(work), "clean", tmp / ARCHIVE, PARTS)
    log.info("wrote a replica of the ZEGGS release (%d takes, %s) to %s", len(release_takes()),
             "split zip" if zipped else "clean/ folder", out)
    return out


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """`python -m pipeline.data.replica OUT [--unzipped] [key=value ...]`."""
    parser = argparse.ArgumentParser(prog="python -m pipeline.data.replica", description=__doc__.splitlines()[0])
    parser.add_argument("out", help="folder to write (e.g. data/raw/zeggs)")
    parser.add_argument("--unzipped", action="store_true", help="write clean/ instead of the split archive")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. data.replica.take_seconds=[3,4]")
    # intermixed: `OUT --unzipped key=value` as well as `OUT key=value --unzipped`
    args = parser.parse_intermixed_args(list(sys.argv[1:] if argv is None else argv))
    cfg = OmegaConf.to_container(compose(["data=zeggs", *args.overrides]), resolve=True)
    check_data_numbers(cfg, ["seed", "data.fps", "data.replica", "synth"])  # type: ignore[arg-type]
    write_replica(args.out, cfg, zipped=not args.unzipped)  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
