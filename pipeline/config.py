"""Configuration: one path for every command, Hydra's compose API and override grammar.

- `compose(overrides)` composes `conf/` (a user command, `python -m pipeline.commands.params`, DVC's Hydra integration).
- `stage_config(argv, keys)` is what a DVC stage reads: params.yaml (the composition DVC records and hashes,
  also after `dvc exp run -S data=zeggs`) with the command line's overrides applied in Hydra's grammar, cut
  down to the keys the stage declares in dvc.yaml, so that reading an undeclared key fails at once.

The grammar is Hydra's everywhere (https://hydra.cc/docs/advanced/override_grammar/basic/): `key=value` sets
an existing key to a typed value (`1` an int, `[a,b]` a list, `null`), `+key=value` adds one, `++key=value`
sets or adds, `~key` deletes, and `group=option` (a folder of conf/) picks a config group: a stage given a
group override composes conf/ afresh, as `python -m pipeline.commands.params` would.
"""
from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any, Iterator, Sequence

from hydra import compose as hydra_compose
from hydra import initialize_config_dir
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override
from hydra.errors import HydraException
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from pipeline.data.options import check_data_numbers
from pipeline.errors import UserError, reason
from pipeline.io import atomic_path, protect, raw_data_folders
from pipeline.limits import check_file, check_override, install
from pipeline.locations import CONF_DIR, ROOT

log = logging.getLogger(__name__)

PARAMS = ROOT / "params.yaml"
HEADER = "# Generated from conf/ by `python -m pipeline.commands.params`; do not edit by hand.\n"
# ValueError/TypeError: Hydra's own checks of an override's shape (`=1`: "must be a string or a list")
_ERRORS = (HydraException, OmegaConfBaseException, ValueError, TypeError)


def groups(config_dir: Path = CONF_DIR) -> set[str]:
    """The config groups of conf/ (its folders): `data`, `model`, ..."""
    return {p.name for p in config_dir.iterdir() if p.is_dir()}


def compose(overrides: Sequence[str] = (), config_name: str = "config", config_dir: Path = CONF_DIR) -> DictConfig:
    """Compose conf/<config_name>.yaml with Hydra overrides (`model=zeggs`, `train.iters=10`, `+x=1`, `~y`)."""
    for override in overrides:
        check_override(str(override))
    try:
        with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
            return hydra_compose(config_name=config_name, overrides=list(overrides))
    except _ERRORS as err:
        raise UserError(f"bad override: {reason(err)}") from None


def parse(argv: Sequence[str]) -> list[Override]:
    """The command line as Hydra overrides; a syntax error is a UserError."""
    for text in argv:
        check_override(str(text))  # bounded before Hydra's parser sees it
    try:
        return OverridesParser.create().parse_overrides(list(argv))
    except _ERRORS as err:
        raise UserError(f"bad override: {reason(err)}") from None


def plain(value: Any) -> Any:
    """OmegaConf containers as plain Python (lists, dicts); anything else unchanged."""
    return OmegaConf.to_container(value, resolve=True) if isinstance(value, (DictConfig, ListConfig)) else value


def take_args(argv: Sequence[str], names: Sequence[str]) -> tuple[dict[str, Any], list[str]]:
    """A command's own arguments (`variant=all,no_oration`, `set=heldout`) out of its command line.

    They are written in the same grammar but are not config keys; a sweep (`a,b`) gives the list of its values.
    Returns ({name: value}, the remaining overrides).
    """
    own: dict[str, Any] = {}
    rest = []
    for text, ov in zip(argv, parse(argv)):
        if ov.key_or_group in names and not ov.is_delete() and not ov.is_add() and not ov.is_force_add():
            value = list(ov.sweep_iterator()) if ov.is_sweep_override() else ov.value()
            own[ov.key_or_group] = plain(value)
        else:
            rest.append(text)
    return own, rest


def split_overrides(argv: Sequence[str], keys: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the overrides of `argv` whose top key is one of `keys`, the others), as written."""
    mine, rest = [], []
    for text, ov in zip(argv, parse(argv)):
        (mine if ov.key_or_group.split(".")[0] in keys else rest).append(text)
    return mine, rest


def read_params(path: str | Path = PARAMS) -> DictConfig:
    """params.yaml as a config; a missing or unreadable file is a UserError."""
    path = Path(path)
    if path.exists():
        check_file(path, "params")
    try:
        cfg = OmegaConf.load(path)
    except (OSError, OmegaConfBaseException, ValueError) as err:
        raise UserError(f"cannot read the parameters ({reason(err)}); run `python -m pipeline.commands.params`",
                        path) from None
    if not isinstance(cfg, DictConfig):
        raise UserError("parameters must be a mapping", path)
    return cfg


def apply_overrides(cfg: DictConfig, argv: Sequence[str]) -> DictConfig:
    """`cfg` with value overrides applied as Hydra applies them to a composed config (a copy)."""
    overrides = parse(argv)
    sweeps = [o.input_line for o in overrides if o.is_sweep_override()]
    if sweeps:
        raise UserError(f"a sweep is not one value: {sweeps[0]!r} (run the command once per value)")
    cfg = cfg.copy()
    OmegaConf.set_struct(cfg, True)  # as Hydra's composition: a new key needs `+key=`
    try:
        ConfigLoaderImpl._apply_overrides_to_config(overrides, cfg)
    except _ERRORS as err:
        raise UserError(f"bad override: {reason(err)}") from None
    OmegaConf.set_struct(cfg, False)
    return cfg


def select(cfg: DictConfig, keys: Sequence[str]) -> DictConfig:
    """Only the dotted `keys` of `cfg` (a stage's declared params), read-only to new keys."""
    out = OmegaConf.create({})
    for key in keys:
        value = OmegaConf.select(cfg, key, default=KeyError)
        if value is KeyError:
            raise UserError(f"the parameters have no `{key}` (run `python -m pipeline.commands.params`)")
        OmegaConf.update(out, key, value, force_add=True)
    OmegaConf.set_struct(out, True)
    return out


def full_config(argv: Sequence[str] = (), params_file: str | Path | None = None) -> DictConfig:
    """params.yaml with the overrides of `argv`; a group override (`model=zeggs`) recomposes conf/ instead."""
    path = Path(params_file) if params_file else Path.cwd() / "params.yaml"
    if not path.exists() and params_file is None:
        path = PARAMS
    known = groups()
    picks = [o for o in parse(argv) if o.key_or_group.split("@")[0] in known]
    if picks:  # resolved, as params.yaml is
        cfg = OmegaConf.create(OmegaConf.to_container(compose(argv), resolve=True))
        if OmegaConf.to_container(compose(), resolve=True) != OmegaConf.to_container(read_params(path)):
            log.warning("%s is not the default composition of conf/; %s composes conf/ afresh with the command "
                        "line only", path, picks[0].input_line)
    else:
        base = read_params(path)
        cfg = follow_interpolations(apply_overrides(base, argv), base, argv)
    return cfg


_REFERENCE = re.compile(r"\$\{([^}]+)\}")


def _leaves(node: Any, path: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    """(path, value) of every leaf of a plain container (dict keys and list indices)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _leaves(value, (*path, index))
    else:
        yield path, node


def _overlaps(a: str, b: str) -> bool:
    """Whether dotted keys `a` and `b` name the same node or one holds the other."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _at(node: Any, path: tuple) -> Any:
    """The value at `path` (keys and list indices) of a config, or KeyError where there is none."""
    for key in path:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError, OmegaConfBaseException):
            return KeyError
    return node


def follow_interpolations(cfg: DictConfig, base: DictConfig, argv: Sequence[str]) -> DictConfig:
    """`cfg` (params.yaml `base` with the overrides of `argv`) with the keys that conf/ derives from an overridden
    key moved with it, as a composition would move them.

    params.yaml holds resolved values, so `train.out_dir: ${paths.models}` is there as `models`: without this, a
    stage run by hand with `paths.models=/tmp/x` would still write into models/. A derived key that `argv` sets
    itself is left to it; one that params.yaml sets to another value than its interpolation gives there (an edit
    by hand) is kept, with a warning.
    """
    keys = [o.key_or_group for o in parse(argv)]
    if not keys:
        return cfg
    moved = False
    for path, value in _leaves(OmegaConf.to_container(compose(), resolve=False)):
        if not isinstance(value, str) or "${" not in value:
            continue
        dotted = ".".join(map(str, path))
        sources = [k for k in keys if any(_overlaps(ref.strip(), k) for ref in _REFERENCE.findall(value))]
        held = _at(base, path)
        if not sources or any(_overlaps(dotted, k) for k in keys) or held is KeyError:
            continue
        probe = base.copy()
        _at(probe, path[:-1])[path[-1]] = value
        if _at(probe, path) != held:
            log.warning("%s stays %r (params.yaml's value, not %s) although %s is overridden", dotted, held, value,
                        sources[0])
            continue
        _at(cfg, path[:-1])[path[-1]] = value
        moved = True
    if moved:
        try:  # `~paths.models` leaves `train.out_dir` nothing to follow
            cfg = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
        except OmegaConfBaseException as err:
            raise UserError(f"bad override: {reason(err)}") from None
    return cfg


def stage_config(argv: Sequence[str], keys: Sequence[str], params_file: str | Path | None = None) -> DictConfig:
    """A DVC stage's parameters: `keys` of params.yaml (its dvc.yaml `params`) with `argv` applied.

    From here on the process's writes refuse the user's data folders (pipeline.io.protect). The numbers of the
    data groups among `keys` are checked first (`pipeline.data.options`): a bad one is a one-line UserError.
    """
    cfg = full_config(argv, params_file)
    values = OmegaConf.to_container(cfg, resolve=True)
    protect(raw_data_folders(values))  # type: ignore[arg-type]
    install(values.get("limits"))  # type: ignore[union-attr]  # the readers' size bounds of this run
    check_data_numbers(values, keys)  # type: ignore[arg-type]  # before the stage reads anything
    return select(cfg, keys)


def write_params(path: str | Path = PARAMS, overrides: Sequence[str] = ()) -> None:
    """Write the composition of conf/ (plus overrides) as params.yaml, as DVC's Hydra integration does."""
    text = HEADER + OmegaConf.to_yaml(compose(overrides), resolve=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
