"""Configuration: DVC stages read the composed params.yaml; stand-alone tools compose conf/ with Hydra."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from omegaconf import DictConfig, OmegaConf

from pipeline.errors import UserError, reason

ROOT = Path(__file__).resolve().parent.parent
# A checkout has conf/ at its top; an installed wheel carries the same files as pipeline/conf (pyproject.toml).
CONF_DIR = ROOT / "conf" if (ROOT / "conf" / "config.yaml").is_file() else Path(__file__).resolve().parent / "conf"
PARAMS = ROOT / "params.yaml"


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose conf/config.yaml with Hydra overrides (`model=zeggs`, `train.iters=10`)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from pipeline.limits import check_override

    for override in overrides:
        check_override(str(override))
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            return hydra_compose(config_name="config", overrides=list(overrides))
    # ValueError/TypeError: Hydra's own checks of an override's shape (`=1`: "must be a string or a list")
    except (HydraException, OmegaConfBaseException, ValueError, TypeError) as err:
        raise UserError(f"bad override: {reason(err)}") from None


def load_params(overrides: Sequence[str] = (), params_file: str | Path | None = None) -> DictConfig:
    """Load params.yaml (what `dvc repro` tracks) and apply dotted `key=value` overrides."""
    path = Path(params_file) if params_file else (Path.cwd() / "params.yaml")
    if not path.exists():
        path = PARAMS
    from pipeline.limits import check_file, check_override, install

    check_file(path, "params")
    for override in overrides:
        check_override(str(override))
    cfg = OmegaConf.load(path)
    bad = [o for o in overrides if "=" not in o]
    if bad:
        raise UserError(f"overrides must look like key=value, got {bad[0]!r}")
    if overrides:
        try:
            cfg = OmegaConf.merge(cfg, OmegaConf.from_dotlist(list(overrides)))
        except Exception as err:  # omegaconf and yaml grammar errors of a value (`style=[a`)
            raise UserError(f"bad override: {reason(err)}") from None
    # Every stage loads its params here: from now on its writes refuse the user's data folders.
    from pipeline.io import protect, raw_data_folders

    plain = OmegaConf.to_container(cfg, resolve=True)
    protect(raw_data_folders(plain))  # type: ignore[arg-type]
    install(plain.get("limits"))  # type: ignore[union-attr]  # the readers' size bounds of this run
    return cfg  # type: ignore[return-value]


def write_params(path: str | Path = PARAMS, overrides: Sequence[str] = ()) -> None:
    """Write the composition of conf/ (plus overrides) as params.yaml, as DVC's Hydra integration does."""
    from pipeline.io import atomic_path

    text = "# Generated from conf/ by `python -m pipeline.config`; do not edit by hand.\n"
    text += OmegaConf.to_yaml(compose(overrides), resolve=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text)


if __name__ == "__main__":
    import sys

    from pipeline.cli import entry_point

    entry_point(lambda: write_params(PARAMS, sys.argv[1:]))()
