"""The `extract@zeggs` stage: the `clean/` folder of the release's split zip, extracted into its own folder.

`python -m pipeline.data.split_zip [key=value ...]` reads `data.archive` (`Zeggs_data.zip`, with `.z01`,
`.z02`, ... beside it, as Info-ZIP's `zip -s` and the ZEGGS release write them) and writes
`data.extract_dir` atomically. The archive's folder is the user's data and is only read. No member is
written outside the extraction folder (absolute names and `..` are refused), and a damaged, truncated or
incomplete archive is a UserError naming the file, never another exception.
"""
from __future__ import annotations

import logging
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Iterator

import numpy as np
from tqdm import tqdm

from pipeline.errors import UserError
from pipeline.limits import max_bytes
from pipeline.io import atomic_dir

log = logging.getLogger(__name__)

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
        except (struct.error, UnicodeDecodeError, ValueError, OverflowError) as err:
            # a damaged directory can hold any bytes: every way of reading them wrongly is the user's file
            self.close()
            raise self._bad(f"corrupt zip directory ({type(err).__name__})") from None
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
            if pos < 0 or pos >= self.starts[-1]:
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
        if disk >= len(self.parts) or offset > self.sizes[disk]:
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
            if total > entry.usize:  # stop a zip bomb as soon as it exceeds what its header declared
                raise self._bad(f"{entry.name}: corrupt compressed data "
                                f"(inflates beyond its declared {entry.usize} bytes)")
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
            try:
                for chunk in self._chunks(entry):
                    out.write(chunk)
            except (struct.error, OverflowError, ValueError) as err:
                raise self._bad(f"{entry.name}: corrupt entry ({type(err).__name__})") from None


def _clean_relpath(name: str) -> Path | None:
    """The path below the archive's `clean/` folder, or None for entries outside it (and folders).

    ValueError for a name that could land outside the extraction folder (zip slip): absolute, a drive
    letter, or `..` anywhere.
    """
    unix = name.replace("\\", "/")
    parts = [p for p in unix.split("/") if p not in ("", ".")]
    if unix.startswith("/") or ".." in parts or (parts and ":" in parts[0]):
        raise ValueError(name)
    if "clean" not in parts[:-1] or unix.endswith("/"):
        return None
    return Path(*parts[parts.index("clean") + 1:])


def extract_clean(zip_path: str | Path, dest: str | Path) -> int:
    """Extract the `clean/` folder of a (split) zip into `dest` atomically; the number of files."""
    dest = Path(dest)
    with SpannedArchive(zip_path) as archive:
        try:
            wanted = [(e, rel) for e in archive.entries if (rel := _clean_relpath(e.name)) is not None]
        except ValueError as err:
            raise UserError(f"unsafe path in archive (would be written outside the extraction folder): {err}",
                            archive.path) from None
        if not wanted:
            raise UserError("archive has no clean/ folder", archive.path)
        limit = max(max_bytes("bvh"), max_bytes("audio"))  # clean/ holds the takes' BVH and audio files
        huge = [e for e, _ in wanted if e.usize > limit]
        if huge:
            raise UserError(f"{huge[0].name} declares {huge[0].usize / 1e6:.1f} MB, beyond the {limit / 1e6:g} MB "
                            "accepted for a take's file (limits.max_file_mb)", archive.path)
        log.info("extracting %d files of clean/ from %s (%d parts) into %s", len(wanted), archive.path,
                 len(archive.parts), dest)
        with atomic_dir(dest) as tmp:
            root = tmp.resolve()
            for entry, rel in tqdm(wanted, desc="extract: clean/", unit="file", disable=None):
                target = (root / rel).resolve()
                if root not in target.parents:  # belt and braces: _clean_relpath already refused such names
                    raise UserError(f"unsafe path in archive: {entry.name}", archive.path)
                archive.extract(entry, target)
    return len(wanted)
