"""The DVC `ingest` stage: validate every BVH/WAV take listed in info.csv and write the take manifest.

`python -m pipeline.data.ingest [key=value ...]` reads `data.*` and `paths.processed` from params.yaml.
The raw folder is the synthetic corpus by default or the real ZEGGS `clean/` folder (`data=zeggs`);
with `data.zip` set to the released split archive (`Zeggs_data.zip` with `.z01`, `.z02` beside it) its
`clean/` folder is first extracted into `data.raw_dir`.

Names: info.csv lists `NNN_Style_K.wav` / `.bvh`, the `clean/` folder holds `NNN_Style_K_x_1_0.wav` / `.bvh`
(length ratio 1.0); either spelling is accepted. Rows of mirrored takes (`..._mirror.bvh`) are skipped:
the features stage mirrors every take itself.

Any bad input raises UserError (one line, naming the file); the manifest is written atomically, so a
failed run leaves no manifest behind.
"""
from __future__ import annotations

import logging
import math
import struct
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Iterator, Mapping, Sequence

import numpy as np
import pandas as pd
from tqdm import tqdm

from pipeline.cli import entry_point
from pipeline.config import load_params
from pipeline.errors import UserError
from pipeline.io import atomic_dir, atomic_path

log = logging.getLogger(__name__)

MANIFEST_COLUMNS = ["take", "style", "bvh", "wav", "frames", "seconds", "split"]
INFO_COLUMNS = ["audio_filename", "anim_bvh", "style", "validation"]
LENGTH_RATIO_SUFFIX = "_x_1_0"
# `Frame Time: 0.016667` is 1/60 rounded to 6 decimals: compare frame rates to this relative precision.
_FPS_REL_TOL = 1e-3
# Used only while params.yaml lacks `data.max_audio_shortfall_s` / `data.max_offset_diff_cm`.
_FALLBACK_SHORTFALL_S = 0.5
_FALLBACK_OFFSET_DIFF_CM = 1e-3
_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


# ---------------------------------------------------------------------------------------------
# info.csv
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InfoRow:
    """One un-mirrored take of info.csv."""

    take: str           # NNN_Style_K
    style: str
    audio_name: str     # as listed, e.g. NNN_Style_K.wav
    bvh_name: str       # as listed, e.g. NNN_Style_K.bvh
    heldout: bool


def _flag(value: Any, info_csv: Path, take: str) -> bool:
    """Parse info.csv's validation flag (TRUE/FALSE, any case; 1/0; yes/no)."""
    text = str(value).strip().lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise UserError(f"take {take}: validation flag must be TRUE or FALSE, found {value!r}", info_csv)


def read_info(info_csv: str | Path, styles: Sequence[str]) -> list[InfoRow]:
    """The un-mirrored takes of an info.csv with the real dataset's columns, style labels checked."""
    info_csv = Path(info_csv)
    if not info_csv.is_file():
        raise UserError("info.csv not found", info_csv)
    try:
        table = pd.read_csv(info_csv, dtype=str, keep_default_na=False, skipinitialspace=True, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise UserError(f"cannot parse CSV ({str(err).splitlines()[0]})", info_csv) from None
    table.columns = [str(c).strip() for c in table.columns]
    missing = [c for c in INFO_COLUMNS if c not in table.columns]
    if missing:
        raise UserError(f"missing column(s) {', '.join(missing)}", info_csv)
    known = set(styles)
    rows: list[InfoRow] = []
    seen: set[str] = set()
    skipped = 0
    for i, rec in enumerate(table[INFO_COLUMNS].itertuples(index=False), start=2):
        audio_name, bvh_name, style, validation = (str(v).strip() for v in rec)
        if not audio_name and not bvh_name:
            continue  # blank line
        if not audio_name or not bvh_name:
            raise UserError(f"line {i}: empty audio_filename or anim_bvh", info_csv)
        if Path(bvh_name).stem.endswith("_mirror"):
            skipped += 1
            continue
        take = Path(bvh_name).stem
        if style not in known:
            raise UserError(f"take {take}: unknown style label {style!r} (known: {', '.join(styles)})", info_csv)
        if take in seen:
            raise UserError(f"take {take} is listed twice", info_csv)
        seen.add(take)
        rows.append(InfoRow(take, style, audio_name, bvh_name, _flag(validation, info_csv, take)))
    if not rows:
        raise UserError("lists no takes", info_csv)
    if skipped:
        log.info("skipped %d mirrored rows of %s (the features stage mirrors every take)", skipped, info_csv)
    return rows


def find_take_file(raw_dir: Path, listed: str) -> Path:
    """The file of a listed name in the raw folder: `NNN_Style_K_x_1_0.ext` or, failing that, as listed."""
    name = Path(listed)
    candidates = [raw_dir / f"{name.stem}{LENGTH_RATIO_SUFFIX}{name.suffix}", raw_dir / name.name]
    for path in candidates:
        if path.is_file():
            return path
    raise UserError(f"missing file (listed in info.csv as {listed})", candidates[0])


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
@dataclass
class _Skeleton:
    path: Path
    names: list[str]
    parents: np.ndarray
    channels: list[list[str]]
    offsets: np.ndarray


def _check_bvh(path: Path, fps: float, ref: _Skeleton | None, offset_tol: float) -> tuple[int, _Skeleton]:
    """Read one BVH and check it: channel layout, frame rate, finite values, same skeleton as `ref`."""
    from pipeline.motion.bvh import read_bvh

    bvh = read_bvh(path)
    motion = np.asarray(bvh.motion)
    n_channels = sum(len(c) for c in bvh.channels)
    if motion.ndim != 2 or motion.shape[1] != n_channels:
        raise UserError(f"motion has {motion.shape[-1] if motion.ndim else 0} values per frame, "
                        f"the hierarchy declares {n_channels} channels", path)
    if motion.shape[0] == 0:
        raise UserError("motion has no frames", path)
    file_fps = 1.0 / bvh.frame_time
    if abs(file_fps - fps) > _FPS_REL_TOL * fps:
        raise UserError(f"frame rate {file_fps:.3f} fps (Frame Time {bvh.frame_time:g}), expected {fps:g} fps "
                        f"(resample with `python -m pipeline.motion.bvh IN OUT --fps {fps:g}`)", path)
    if not np.all(np.isfinite(motion)):
        frame = int(np.flatnonzero(~np.all(np.isfinite(motion), axis=1))[0])
        raise UserError(f"NaN or infinite channel value in frame {frame}", path)
    offsets = np.asarray(bvh.offsets, dtype=np.float64)
    if not np.all(np.isfinite(offsets)):
        raise UserError("NaN or infinite joint OFFSET", path)
    skel = _Skeleton(path, list(bvh.names), np.asarray(bvh.parents), [list(c) for c in bvh.channels], offsets)
    if ref is not None:
        _same_skeleton(skel, ref, offset_tol)
    return motion.shape[0], skel


def _same_skeleton(skel: _Skeleton, ref: _Skeleton, offset_tol: float) -> None:
    """UserError unless `skel` has the joints, hierarchy, channels and offsets of `ref`."""
    where = f"from {ref.path.name}"
    if skel.names != ref.names:
        if len(skel.names) != len(ref.names):
            raise UserError(f"skeleton has {len(skel.names)} joints, {len(ref.names)} in {ref.path.name}", skel.path)
        j = next(i for i, (a, b) in enumerate(zip(skel.names, ref.names)) if a != b)
        raise UserError(f"skeleton differs: joint {j} is {skel.names[j]!r}, {ref.names[j]!r} in {ref.path.name}",
                        skel.path)
    if not np.array_equal(skel.parents, ref.parents):
        j = int(np.flatnonzero(skel.parents != ref.parents)[0])
        raise UserError(f"skeleton differs: joint {skel.names[j]} has a parent different {where}", skel.path)
    if skel.channels != ref.channels:
        j = next(i for i, (a, b) in enumerate(zip(skel.channels, ref.channels)) if a != b)
        raise UserError(f"skeleton differs: joint {skel.names[j]} has channels {' '.join(skel.channels[j])}, "
                        f"{' '.join(ref.channels[j])} in {ref.path.name}", skel.path)
    diff = np.abs(skel.offsets - ref.offsets).max(axis=1)
    if np.any(diff > offset_tol):
        j = int(np.argmax(diff))
        raise UserError(f"skeleton differs: joint {skel.names[j]} OFFSET differs by {diff[j]:.4g} cm {where} "
                        f"(tolerance data.max_offset_diff_cm = {offset_tol:g})", skel.path)


def _check_wav(path: Path, motion_seconds: float, max_shortfall_s: float) -> float:
    """Decode one audio file fully (readable, finite) and check it covers the motion; its length in s."""
    from pipeline.audio import read_audio

    samples, sr = read_audio(path)
    seconds = samples.shape[0] / sr
    if seconds < motion_seconds - max_shortfall_s:
        raise UserError(f"audio is {seconds:.2f} s, shorter than the motion's {motion_seconds:.2f} s by more than "
                        f"data.max_audio_shortfall_s = {max_shortfall_s:g} s", path)
    return seconds


def build_manifest(raw_dir: str | Path, info_csv: str | Path, styles: Sequence[str], fps: float,
                   max_audio_shortfall_s: float, max_offset_diff_cm: float) -> pd.DataFrame:
    """Validate every take of info.csv in `raw_dir`; the manifest table (MANIFEST_COLUMNS)."""
    raw_dir = Path(raw_dir)
    if not raw_dir.is_dir():
        raise UserError("raw data folder not found", raw_dir)
    rows = read_info(info_csv, styles)
    ref: _Skeleton | None = None
    records = []
    for row in tqdm(rows, desc="ingest: validating takes", unit="take", disable=None):
        bvh_path = find_take_file(raw_dir, row.bvh_name)
        wav_path = find_take_file(raw_dir, row.audio_name)
        frames, skel = _check_bvh(bvh_path, fps, ref, max_offset_diff_cm)
        ref = ref or skel
        seconds = frames / fps
        _check_wav(wav_path, seconds, max_audio_shortfall_s)
        records.append({"take": row.take, "style": row.style, "bvh": str(bvh_path), "wav": str(wav_path),
                        "frames": frames, "seconds": round(seconds, 6),
                        "split": "heldout" if row.heldout else "train"})
    table = pd.DataFrame.from_records(records, columns=MANIFEST_COLUMNS)
    if not (table["split"] == "train").any():
        raise UserError("every take is marked validation=TRUE: nothing is left to train on", info_csv)
    return table


def write_manifest(table: pd.DataFrame, path: str | Path) -> None:
    """Write the manifest CSV atomically."""
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False)


# ---------------------------------------------------------------------------------------------
# the released split zip
# ---------------------------------------------------------------------------------------------
_EOCD = struct.Struct("<IHHHHIIH")
_EOCD_SIG = 0x06054B50
_EOCD64_LOC = struct.Struct("<IIQI")
_EOCD64_LOC_SIG = 0x07064B50
_EOCD64 = struct.Struct("<IQHHIIQQQQ")
_EOCD64_SIG = 0x06064B50
_CDIR = struct.Struct("<IHHHHHHIIIHHHHHII")
_CDIR_SIG = 0x02014B50
_LOCAL = struct.Struct("<IHHHHHIIIHH")
_LOCAL_SIG = 0x04034B50
_CHUNK = 1 << 20


@dataclass(frozen=True)
class _Entry:
    name: str
    method: int
    flags: int
    crc: int
    csize: int
    usize: int
    disk: int
    offset: int


class SpannedArchive:
    """A zip split into parts (`.z01`, `.z02`, ..., `.zip`, as `zip -s` and the ZEGGS release write them).

    Python's zipfile cannot read these: each entry's offset counts from the start of the part ("disk")
    it begins on. This reader maps (disk, offset) onto the parts in order, reads entries that straddle
    parts, and checks every CRC.
    """

    def __init__(self, zip_path: str | Path) -> None:
        self.path = Path(zip_path)
        if not self.path.is_file():
            raise UserError("zip archive not found", self.path)
        self.parts = self._find_parts(self.path)
        self.sizes = [p.stat().st_size for p in self.parts]
        self.starts = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64).tolist()
        self._handles: dict[int, BinaryIO] = {}
        try:
            self.entries = self._read_directory()
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _find_parts(zip_path: Path) -> list[Path]:
        """`name.z01`, `name.z02`, ... while they exist, then `name.zip` last."""
        parts = []
        k = 1
        while (part := zip_path.with_suffix(f".z{k:02d}")).is_file():
            parts.append(part)
            k += 1
        return parts + [zip_path]

    def close(self) -> None:
        """Close the open part files."""
        for handle in self._handles.values():
            handle.close()
        self._handles.clear()

    def __enter__(self) -> "SpannedArchive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _bad(self, problem: str) -> UserError:
        return UserError(f"{problem} (parts found: {', '.join(p.name for p in self.parts)})", self.path)

    def _read(self, pos: int, n: int) -> bytes:
        """`n` bytes at absolute position `pos` of the parts laid end to end."""
        out = bytearray()
        while n > 0:
            if pos >= self.starts[-1]:
                raise self._bad("archive ends early: an entry runs past the last part")
            k = int(np.searchsorted(self.starts, pos, side="right")) - 1
            handle = self._handles.get(k)
            if handle is None:
                handle = self._handles[k] = open(self.parts[k], "rb")
            handle.seek(pos - self.starts[k])
            chunk = handle.read(min(n, self.starts[k + 1] - pos))
            if not chunk:
                raise self._bad(f"cannot read {self.parts[k].name}")
            out += chunk
            pos += len(chunk)
            n -= len(chunk)
        return bytes(out)

    def _abs(self, disk: int, offset: int) -> int:
        if disk >= len(self.parts):
            raise self._bad(f"archive refers to part {disk + 1} of its parts, only {len(self.parts)} found")
        return self.starts[disk] + offset

    def _read_directory(self) -> list[_Entry]:
        last = len(self.parts) - 1
        tail_len = min(self.sizes[last], _EOCD.size + 0xFFFF)
        tail = self._read(self.starts[last + 1] - tail_len, tail_len)
        at = tail.rfind(struct.pack("<I", _EOCD_SIG))
        if at < 0 or at + _EOCD.size > len(tail):
            raise self._bad("not a zip archive (no end-of-central-directory record)")
        _, disk, cd_disk, _, n_entries, cd_size, cd_offset, _ = _EOCD.unpack_from(tail, at)
        eocd_pos = self.starts[last + 1] - tail_len + at
        loc_pos = eocd_pos - _EOCD64_LOC.size
        if loc_pos >= 0:
            loc = self._read(loc_pos, _EOCD64_LOC.size)
            sig, disk64, off64, total_disks = _EOCD64_LOC.unpack(loc)
            if sig == _EOCD64_LOC_SIG:  # zip64: the real counts live in the zip64 record
                rec = self._read(self._abs(disk64, off64), _EOCD64.size)
                sig, _, _, _, disk, cd_disk, _, n_entries, cd_size, cd_offset = _EOCD64.unpack(rec)
                if sig != _EOCD64_SIG:
                    raise self._bad("corrupt zip64 end record")
        if disk != last:
            raise self._bad(f"archive has {disk + 1} parts, {len(self.parts)} found beside it")
        cdir = self._read(self._abs(cd_disk, cd_offset), cd_size)
        entries = []
        pos = 0
        for _ in range(n_entries):
            if pos + _CDIR.size > len(cdir):
                raise self._bad("corrupt central directory")
            (sig, _, _, flags, method, _, _, crc, csize, usize, n_name, n_extra, n_comment, e_disk, _, _,
             offset) = _CDIR.unpack_from(cdir, pos)
            if sig != _CDIR_SIG:
                raise self._bad("corrupt central directory")
            name_raw = cdir[pos + _CDIR.size: pos + _CDIR.size + n_name]
            name = name_raw.decode("utf-8" if flags & 0x800 else "cp437")
            extra = cdir[pos + _CDIR.size + n_name: pos + _CDIR.size + n_name + n_extra]
            usize, csize, offset, e_disk = self._zip64_fields(extra, usize, csize, offset, e_disk)
            entries.append(_Entry(name, method, flags, crc, csize, usize, e_disk, offset))
            pos += _CDIR.size + n_name + n_extra + n_comment
        return entries

    @staticmethod
    def _zip64_fields(extra: bytes, usize: int, csize: int, offset: int, disk: int) -> tuple[int, int, int, int]:
        """Replace saturated 32-bit fields with the 64-bit values of the zip64 extra field."""
        pos = 0
        while pos + 4 <= len(extra):
            tag, size = struct.unpack_from("<HH", extra, pos)
            if tag == 0x0001:
                data, at = extra[pos + 4: pos + 4 + size], 0
                fields = []
                for value, width in ((usize, 8), (csize, 8), (offset, 8), (disk, 4)):
                    saturated = value == (0xFFFFFFFF if width == 8 else 0xFFFF)
                    if saturated and at + width <= len(data):
                        value = int.from_bytes(data[at: at + width], "little")
                        at += width
                    fields.append(value)
                return fields[0], fields[1], fields[2], fields[3]
            pos += 4 + size
        return usize, csize, offset, disk

    def _chunks(self, entry: _Entry) -> Iterator[bytes]:
        """The decompressed bytes of one entry, in chunks, CRC checked."""
        start = self._abs(entry.disk, entry.offset)
        header = self._read(start, _LOCAL.size)
        sig, _, _, _, _, _, _, _, _, n_name, n_extra = _LOCAL.unpack(header)
        if sig != _LOCAL_SIG:
            raise self._bad(f"{entry.name}: bad local header (damaged or mis-ordered parts)")
        if entry.flags & 0x1:
            raise self._bad(f"{entry.name}: encrypted entries are not supported")
        if entry.method not in (0, 8):
            raise self._bad(f"{entry.name}: compression method {entry.method} is not supported (stored or deflate)")
        pos = start + _LOCAL.size + n_name + n_extra
        left = entry.csize
        inflate = zlib.decompressobj(-15) if entry.method == 8 else None
        crc = 0
        total = 0
        while left > 0:
            raw = self._read(pos, min(_CHUNK, left))
            pos += len(raw)
            left -= len(raw)
            try:
                data = inflate.decompress(raw) if inflate else raw
            except zlib.error as err:
                raise self._bad(f"{entry.name}: corrupt compressed data ({err})") from None
            crc = zlib.crc32(data, crc)
            total += len(data)
            yield data
        if inflate is not None:
            data = inflate.flush()
            crc = zlib.crc32(data, crc)
            total += len(data)
            yield data
        if crc != entry.crc or total != entry.usize:
            raise self._bad(f"{entry.name}: CRC or size mismatch (damaged part?)")

    def extract(self, entry: _Entry, dest: Path) -> None:
        """Write one entry's content to `dest`."""
        dest.parent.mkdir(parents=True, exist_ok=True)
        with open(dest, "wb") as out:
            for chunk in self._chunks(entry):
                out.write(chunk)


def _clean_relpath(name: str) -> Path | None:
    """The path below the archive's `clean/` folder, or None for entries outside it (and folders)."""
    parts = [p for p in name.replace("\\", "/").split("/") if p not in ("", ".")]
    if "clean" not in parts[:-1] or name.endswith("/"):
        return None
    rel = parts[parts.index("clean") + 1:]
    if ".." in rel or name.startswith("/"):
        raise ValueError(name)
    return Path(*rel)


def extract_clean(zip_path: str | Path, dest: str | Path) -> int:
    """Extract the `clean/` folder of a (split) zip into `dest` atomically; the number of files."""
    dest = Path(dest)
    with SpannedArchive(zip_path) as archive:
        try:
            wanted = [(e, rel) for e in archive.entries if (rel := _clean_relpath(e.name)) is not None]
        except ValueError as err:
            raise UserError(f"unsafe path in archive: {err}", archive.path) from None
        if not wanted:
            raise UserError("archive has no clean/ folder", archive.path)
        log.info("extracting %d files of clean/ from %s (%d parts) into %s", len(wanted), archive.path,
                 len(archive.parts), dest)
        with atomic_dir(dest) as tmp:
            for entry, rel in tqdm(wanted, desc="ingest: extracting clean/", unit="file", disable=None):
                archive.extract(entry, tmp / rel)
    return len(wanted)


# ---------------------------------------------------------------------------------------------
# the stage
# ---------------------------------------------------------------------------------------------
def _tolerance(data: Mapping[str, Any], key: str, fallback: float) -> float:
    value = data.get(key)
    if value is None:
        log.warning("params.yaml lacks data.%s: using %g", key, fallback)
        return fallback
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise UserError(f"data.{key} must be a non-negative number, got {value}")
    return value


def extract_if_needed(data: Mapping[str, Any]) -> Path:
    """Extract `data.zip`'s clean/ folder into `data.raw_dir` unless already there; the raw folder."""
    raw_dir = Path(data["raw_dir"])
    if not data.get("zip"):
        return raw_dir
    if raw_dir.is_dir() and any(raw_dir.iterdir()):
        # extraction is atomic, so an existing folder is a complete earlier extraction
        log.info("%s already holds the extracted clean/ folder: not extracting %s again", raw_dir, data["zip"])
    else:
        extract_clean(data["zip"], raw_dir)
    return raw_dir


def run(cfg: Mapping[str, Any]) -> pd.DataFrame:
    """Extract the archive if asked, validate the raw folder, write the manifest; the manifest table."""
    data = cfg["data"]
    raw_dir = extract_if_needed(data)
    table = build_manifest(raw_dir, data["info_csv"], list(data["styles"]), float(data["fps"]),
                           _tolerance(data, "max_audio_shortfall_s", _FALLBACK_SHORTFALL_S),
                           _tolerance(data, "max_offset_diff_cm", _FALLBACK_OFFSET_DIFF_CM))
    out = Path(cfg["paths"]["processed"]) / "manifest.csv"
    write_manifest(table, out)
    counts = table["split"].value_counts().to_dict()
    log.info("wrote %s: %d takes (%d train, %d heldout), %.1f min", out, len(table), counts.get("train", 0),
             counts.get("heldout", 0), table["seconds"].sum() / 60.0)
    return table


@entry_point
def main(argv: Sequence[str] | None = None) -> None:
    """`python -m pipeline.data.ingest [--extract-only] [key=value ...]`: the DVC `ingest` stage.

    `--extract-only` only extracts `data.zip` into `data.raw_dir` (for a DVC stage of its own, since
    the ingest stage depends on the raw folder).
    """
    from omegaconf import OmegaConf

    args = list(sys.argv[1:] if argv is None else argv)
    extract_only = "--extract-only" in args
    cfg = OmegaConf.to_container(load_params([a for a in args if a != "--extract-only"]), resolve=True)
    if extract_only:
        if not cfg["data"].get("zip"):  # type: ignore[index, union-attr]
            raise UserError("--extract-only needs data.zip=PATH/Zeggs_data.zip")
        extract_if_needed(cfg["data"])  # type: ignore[index, arg-type]
        return
    run(cfg)  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
