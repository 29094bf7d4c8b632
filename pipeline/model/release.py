"""The authors' released model folder -> one of our checkpoints (`python -m pipeline.commands.importer`).

A release (docs/authors.md, "Released checkpoints") holds `saved_models/{speech_encoder,decoder,style_encoder}.pt`
(whole pickled modules, read by `pipeline.model.importer` without running any pickled code), `options.json`
(layer sizes) and `processed_v1/{stats.npz,data_definition.json}` (normalisation statistics; joint names, parents, dt).
The result is a checkpoint as the train stage writes it for generation: `model` (state dict, statistics
included), `model_cfg` (conf/model/zeggs.yaml with the release's sizes) and `skeleton`.

Two things the release does not hold as we do:
- `audio_input_std` is one pooled number (the authors' statistics, `features.audio_std: pooled`): it is
  repeated over the audio bins, which normalises exactly as the pooled std does.
- No file carries bone offsets. Generated BVHs take them from the style example (pipeline.generation.generator writes
  on the example's skeleton); the checkpoint's own offsets, used only when no example clip is given, are the
  mean local joint positions of the release's statistics (the lpos block of `anim_output_mean`).
"""
from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from pipeline.errors import UserError, reason
from pipeline.generation.checkpoint import check_sizes
from pipeline.io import atomic_path
from pipeline.limits import check_file
from pipeline.model import importer
from pipeline.model.zeggs import STAT_KEYS, ZeroEGGS, build_model
from pipeline.motion.features import block_slices

log = logging.getLogger(__name__)

MODEL_FILES = {"speech": "speech_encoder.pt", "decoder": "decoder.pt", "style": "style_encoder.pt"}
DEFAULT_PROCESSED = "processed_v1"
CHECKPOINT = "checkpoint.pt"


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise UserError("missing from the release folder", path)
    check_file(path, "json")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise UserError(f"not readable JSON ({str(err).splitlines()[0]})", path) from None


def _get(tree: Mapping, keys: str, path: Path) -> Any:
    """tree['a']['b'] for keys 'a.b'; UserError naming the missing key and the file."""
    node: Any = tree
    for key in keys.split("."):
        if not isinstance(node, Mapping) or key not in node:
            raise UserError(f"has no {keys!r}", path)
        node = node[key]
    return node


def _size(tree: Mapping, keys: str, path: Path) -> int:
    """A layer size of options.json: a positive integer (bool and float are not sizes), else a UserError."""
    value = _get(tree, keys, path)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise UserError(f"{keys} must be a positive integer, got {value!r}", path)
    return value


def _hierarchy(definition: Any, path: Path) -> tuple[list[str], list[int], float]:
    """bone_names, parents and dt of data_definition.json, checked: unique names, parents before children."""
    if not isinstance(definition, Mapping):
        raise UserError("expected a JSON object", path)
    names, parents, dt = (_get(definition, k, path) for k in ("bone_names", "parents", "dt"))
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names) or len(set(names)) != len(
            names):
        raise UserError("bone_names must be a list of unique, non-empty joint names", path)
    if not isinstance(parents, list) or not all(isinstance(p, int) and not isinstance(p, bool) for p in parents) or (
            len(names) != len(parents) or not names or parents[0] != -1
            or any(not 0 <= p < i for i, p in enumerate(parents) if i)):
        raise UserError("bone_names and parents do not form a hierarchy (parents before children, root first)", path)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)):
        raise UserError(f"dt must be a number of seconds, got {dt!r}", path)
    return names, parents, float(dt)


def release_paths(release: Path) -> dict[str, Path]:
    """Every file of a release folder, by role; UserError naming the first one missing."""
    release = Path(release)
    if not release.is_dir():
        raise UserError("release folder not found", release)
    options = release / "options.json"
    opts = _read_json(options)
    if not isinstance(opts, Mapping):
        raise UserError("expected a JSON object", options)
    processed = DEFAULT_PROCESSED  # options.json names the statistics folder (paths.path_processed_data)
    if isinstance(opts.get("paths"), Mapping) and opts["paths"].get("path_processed_data"):
        processed = Path(str(opts["paths"]["path_processed_data"]).replace("\\", "/")).name
        if processed in ("", ".", ".."):  # the statistics folder lies inside the release, whatever the path says
            raise UserError(f"paths.path_processed_data {opts['paths']['path_processed_data']!r} names no folder",
                            options)
    paths = {role: release / "saved_models" / name for role, name in MODEL_FILES.items()}
    paths.update(options=options, stats=release / processed / "stats.npz",
                 definition=release / processed / "data_definition.json")
    for path in paths.values():
        if not path.is_file():
            raise UserError("missing from the release folder", path)
    return paths


def _fps(dt: float, path: Path) -> float:
    """Frame rate of the release's dt (written rounded, 0.016667): snapped to a whole rate when that close."""
    if not np.isfinite(dt) or dt <= 0:
        raise UserError(f"dt must be a positive number of seconds, got {dt}", path)
    fps = 1.0 / dt
    if not np.isfinite(fps):  # a subnormal dt
        raise UserError(f"dt {dt} s is too small to be a frame time", path)
    return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps


def model_config(opts: Mapping, paths: Mapping[str, Path], ckpts: Mapping[str, importer.AuthorsCheckpoint],
                 n_joints: int, audio_dim: int, dt: float, base: Mapping) -> dict[str, Any]:
    """conf/model/zeggs.yaml (`base`) with the sizes the release's options and tensors fix."""
    src = paths["options"]
    dec, sp, st = (_get(opts, f"net_opt.{k}", src) for k in ("decoder", "speech_encoder", "style_encoder"))
    if _get(dec, "rnn_cond", src) != "normal":
        raise UserError(f"decoder rnn_cond {dec['rnn_cond']!r}: only the v1 'normal' decoder can be imported", src)
    if _get(st, "type", src) != "attn" or not _get(st, "use_vae", src):
        raise UserError("style encoder must be the attention VAE ('type': 'attn', 'use_vae': true)", src)
    cfg = json.loads(json.dumps(dict(base)))  # a plain deep copy
    speech_sd, style_sd, dec_sd = (ckpts[k].state_dict for k in ("speech", "style", "decoder"))

    def shape(sd: Mapping[str, torch.Tensor], key: str, role: str) -> tuple[int, ...]:
        if key not in sd or sd[key].ndim < 1 or min(sd[key].shape) < 1:
            raise UserError(f"has no tensor {key!r} (or an empty one)", paths[role])
        return tuple(sd[key].shape)

    sizes = {k: _size(opts, f"net_opt.{k}", src) for k in (
        "speech_encoder.nhidden", "speech_encoder.speech_encoding_size", "style_encoder.nhidden",
        "style_encoder.style_encoding_size", "decoder.nhidden", "decoder.num_rnn_layers")}
    cfg["speech"].update(hidden_dim=sizes["speech_encoder.nhidden"],
                         output_dim=sizes["speech_encoder.speech_encoding_size"],
                         kernel_size=shape(speech_sd, "layer1.weight", "speech")[-1])
    cfg["style"].update(hidden_dim=sizes["style_encoder.nhidden"],
                        embedding_dim=sizes["style_encoder.style_encoding_size"],
                        kernel_size=shape(style_sd, "encoder.convs.0.conv.weight", "style")[-1],
                        gaze_zero="raw")  # the authors zero the raw gaze, then normalise (docs/features.md)
    attn = ckpts["style"].modules.get("encoder.blocks.0.attention.multi_head_attention")
    if attn is not None and "num_heads" in attn[1]:
        heads = attn[1]["num_heads"]
        if isinstance(heads, bool) or not isinstance(heads, int) or heads < 1:
            raise UserError(f"style encoder's num_heads must be a positive integer, got {heads!r}", paths["style"])
        cfg["style"]["heads"] = heads
    cfg["generator"].update(hidden_dim=sizes["decoder.nhidden"], layers=sizes["decoder.num_rnn_layers"],
                            init_hidden_dim=shape(dec_sd, "cell_state_encoder.layer0.weight", "decoder")[0],
                            style_skip=False)
    cfg.update(n_joints=int(n_joints), audio_dim=int(audio_dim), dt=float(dt))
    return cfg


def release_stats(path: Path, n_joints: int) -> dict[str, np.ndarray]:
    """The release's stats.npz as our statistics: the pooled audio std repeated over the audio bins."""
    check_file(path, "npz")
    try:
        with np.load(path, allow_pickle=False) as z:
            raw = {k: np.asarray(z[k]) for k in z.files}
    # a damaged member surfaces as zipfile's BadZipFile, zlib's error, EOFError or NotImplementedError
    except Exception as err:  # noqa: BLE001 -- any failure to read the archive is the file's fault
        raise UserError(f"not a readable .npz ({reason(err)})", path) from None
    missing = [k for k in STAT_KEYS if k not in raw]
    if missing:
        raise UserError(f"has no {', '.join(missing)}", path)
    bad = [k for k in STAT_KEYS if raw[k].dtype.kind not in "fiu"]
    if bad:
        raise UserError(f"{bad[0]} holds {raw[bad[0]].dtype} values, numbers expected", path)
    stats = {k: raw[k].astype(np.float64) for k in STAT_KEYS}
    if stats["audio_input_mean"].ndim != 1 or stats["audio_input_mean"].size < 1:
        raise UserError(f"audio_input_mean has shape {stats['audio_input_mean'].shape}, a vector expected", path)
    audio_dim = stats["audio_input_mean"].size
    if stats["audio_input_std"].size == 1:  # pooled: one std for every bin
        stats["audio_input_std"] = np.full(audio_dim, float(stats["audio_input_std"].ravel()[0]))
    out_dim = block_slices(n_joints)["gaze"].start
    for key, dim in (("anim_input_mean", out_dim + 3), ("anim_input_std", out_dim + 3), ("anim_output_mean", out_dim),
                     ("anim_output_std", out_dim), ("audio_input_std", audio_dim)):
        if stats[key].shape != (dim,):
            raise UserError(f"{key} has shape {stats[key].shape}, {dim} values expected for {n_joints} joints", path)
    # normalising divides by the stds: a NaN one would generate NaN motion without a word
    nonfinite = [k for k in STAT_KEYS if not np.isfinite(stats[k]).all()]
    if nonfinite:
        raise UserError(f"{nonfinite[0]} holds NaN or infinite values", path)
    negative = [k for k in STAT_KEYS if k.endswith("_std") and (stats[k] < 0).any()]
    if negative:  # a zero std is a constant dimension (divided by 1); a negative one is no std at all
        raise UserError(f"{negative[0]} holds negative values", path)
    return stats


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _build_checked(cfg: dict[str, Any], ckpts: Mapping[str, importer.AuthorsCheckpoint],
                   paths: Mapping[str, Path]) -> ZeroEGGS:
    """The model of `cfg`, after its shapes were checked against the release's tensors on the meta device: sizes
    in options.json that a corrupt file made absurd (10**12 units) are refused before any memory is allocated."""
    weights = {f"{role}.{k}": v for role, c in ckpts.items() for k, v in c.state_dict.items()}
    try:
        check_sizes(cfg, weights)  # before the meta build: it loops once per layer
        with torch.device("meta"):
            probe = build_model(cfg)
    # the model code raises or asserts on impossible sizes (heads not dividing the width, zero layers)
    except (RuntimeError, ValueError, TypeError, OverflowError, AssertionError) as err:
        raise UserError(f"sizes do not make a model ({reason(err)})", paths["options"]) from None
    for role, part, table in (("speech", probe.speech_encoder, importer.SPEECH_KEYS),
                              ("style", probe.style_encoder, importer.STYLE_KEYS),
                              ("decoder", probe.generator, importer.DECODER_KEYS)):
        importer.check_shapes(part, ckpts[role].state_dict, table, paths[role])
    return build_model(cfg)


def import_release(release: str | Path, out: str | Path, base_model_cfg: Mapping, settings: Mapping) -> Path:
    """Convert a release folder into `out/checkpoint.pt` (written atomically); returns its path.

    `settings` are the `audio` and `features` settings stored with it (generation computes its inputs with them).
    """
    if Path(out).exists() and not Path(out).is_dir():
        raise UserError("out must be a folder (the checkpoint is written into it)", out)
    paths = release_paths(Path(release))
    if Path(out).resolve().is_relative_to(Path(release).resolve()):
        raise UserError("out must be outside the release folder (the release is only read)", out)
    opts = _read_json(paths["options"])
    definition = _read_json(paths["definition"])
    names, parents, dt = _hierarchy(definition, paths["definition"])
    fps = _fps(dt, paths["definition"])
    stats = release_stats(paths["stats"], len(names))
    ckpts = {role: importer.read_checkpoint(paths[role]) for role in MODEL_FILES}
    cfg = model_config(opts, paths, ckpts, len(names), stats["audio_input_mean"].size, 1.0 / fps, base_model_cfg)
    model = _build_checked(cfg, ckpts, paths)
    importer.check_speech_padding(ckpts["speech"], paths["speech"])
    importer.load_mapped(model.speech_encoder, ckpts["speech"].state_dict, importer.SPEECH_KEYS, paths["speech"])
    importer.load_mapped(model.style_encoder, ckpts["style"].state_dict, importer.STYLE_KEYS, paths["style"])
    importer.load_mapped(model.generator, ckpts["decoder"].state_dict, importer.DECODER_KEYS, paths["decoder"])
    model.set_stats(stats)
    lpos = block_slices(len(names))["lpos"]
    offsets = stats["anim_output_mean"][lpos].reshape(len(names), 3)
    skeleton = {"names": names, "parents": parents, "offsets": offsets.tolist(), "fps": fps}
    source = {"kind": "authors_release", "release": str(Path(release).resolve()),
              "files": {str(p.relative_to(Path(release))): _sha256(p) for p in paths.values()},
              "audio_std": "pooled", "offsets": "mean local joint positions of stats.npz (outputs use the style BVH's)"}
    target = Path(out) / CHECKPOINT
    with atomic_path(target) as tmp:
        torch.save({"model": model.state_dict(), "model_cfg": cfg, "skeleton": skeleton, "source": source,
                    "audio": dict(settings["audio"]), "features": dict(settings["features"])}, tmp)
    log.info("imported %s (%d joints, %d parameters) into %s", release, len(names),
             sum(p.numel() for p in model.parameters()), target)
    return target
