"""Simulated MUSHRA study with the paper's design, standing in for the unpublished real ratings.

Generative model, per study x dataset run with n participants and G pages (page g shows style(g) in the
style study) and for each system s:

    e[p, g, s] = sqrt(v_p) z_p + sqrt(v_g) z_g + sqrt(v_ps) z_ps + sqrt(v_e) eps_pgs   (all z, eps ~ N(0, 1))
    latent     = mu_s + shift[s, style(g)] + sigma_s * e'[p, g, s]
    rating     = clip(round(latent), lo, hi)

with v_* the configured variance shares (participant, page, participant x system, residual) and e' the
deviations e of each system standardised to mean 0, SD 1 over the run's ratings: a run is a finite sample
(a few hundred ratings per system) whose moments would otherwise miss the targets by a couple of points by
chance, while the paper reports exactly such sample moments. (mu_s, sigma_s) are solved so that the clipped,
rounded normal (a mixture over styles in the style study) has the target mean and SD of Table 2.
The `simulate_ratings` stage (`pipeline/stages/simulate_ratings.py`) writes it.
"""
from __future__ import annotations

import logging
from typing import Any, Mapping

import numpy as np
import pandas as pd
from scipy import optimize, special

from analysis.errors import UserError


log = logging.getLogger(__name__)
VARIANCE_KEYS = ("participant", "page", "participant_system", "residual")


def rating_moments(mu: float, sigma: float, shifts: np.ndarray, lo: int, hi: int) -> tuple[float, float]:
    """Mean and SD of clip(round(N(mu + shift, sigma)), lo, hi), shifts equally weighted."""
    k = np.arange(lo, hi + 1, dtype=float)
    edges = np.concatenate([[-np.inf], k[:-1] + 0.5, [np.inf]])
    centre = mu + np.asarray(shifts, float)[:, None]
    prob = np.diff(special.ndtr((edges[None, :] - centre) / sigma), axis=1).mean(axis=0)
    mean = float(prob @ k)
    return mean, float(np.sqrt(max(prob @ (k - mean) ** 2, 0.0)))


def calibrate(mean: float, sd: float, shifts: np.ndarray, lo: int, hi: int) -> tuple[float, float]:
    """Latent (mu, sigma) whose clipped, rounded ratings have the target mean and SD."""
    def gap(x: np.ndarray) -> np.ndarray:
        m, s = rating_moments(x[0], float(np.exp(x[1])), shifts, lo, hi)
        return np.array([m - mean, s - sd])

    sol = optimize.least_squares(gap, x0=np.array([mean, np.log(sd)]), xtol=1e-12, ftol=1e-12, gtol=1e-12)
    if np.max(np.abs(sol.fun)) > 1e-6:
        raise UserError(f"no latent normal gives ratings with mean {mean} and SD {sd} on [{lo}, {hi}]")
    return float(sol.x[0]), float(np.exp(sol.x[1]))


def _shift_matrix(cfg: Mapping[str, Any], systems: list[str], styles: list[str]) -> np.ndarray:
    table = cfg.get("style_shift") or {}
    out = np.zeros((len(systems), len(styles)))
    for sys, per in table.items():
        if sys not in systems:
            raise UserError(f"style_shift names unknown system {sys!r}")
        for sty, v in per.items():
            if sty not in styles:
                raise UserError(f"style_shift names unknown style {sty!r}")
            out[systems.index(sys), styles.index(sty)] = float(v)
    return out


def simulate_run(rng: np.random.Generator, study: str, dataset: str, n: int, cfg: Mapping[str, Any],
                 first_id: int) -> pd.DataFrame:
    """Ratings of one run in long format (participant-major, then page, then system)."""
    systems = [str(s) for s in cfg["systems"]]
    two = study in set(cfg.get("two_factor_studies", []))
    styles = [str(s) for s in cfg["styles"]] if two else [""]
    per = int(cfg["samples_per_style"]) if two else int(cfg["pages"])
    n_pages = len(styles) * per if two else per
    page_style = np.repeat(np.arange(len(styles)), per) if two else np.zeros(n_pages, int)
    lo, hi = (int(v) for v in cfg["scale"])
    share = np.array([float(cfg["variance"][k]) for k in VARIANCE_KEYS])
    if np.any(share < 0) or not np.isclose(share.sum(), 1.0):
        raise UserError("simulate.variance shares must be >= 0 and sum to 1")
    try:
        targets = cfg["targets"][study][dataset]
    except KeyError:
        raise UserError(f"no simulate.targets for study {study!r} on {dataset!r}") from None
    shifts = _shift_matrix(cfg, systems, styles) if two else np.zeros((len(systems), 1))
    ns = len(systems)
    e = (np.sqrt(share[0]) * rng.standard_normal((n, 1, 1))
         + np.sqrt(share[1]) * rng.standard_normal((1, n_pages, 1))
         + np.sqrt(share[2]) * rng.standard_normal((n, 1, ns))
         + np.sqrt(share[3]) * rng.standard_normal((n, n_pages, ns)))
    e = (e - e.mean(axis=(0, 1), keepdims=True)) / e.std(axis=(0, 1), keepdims=True)
    latent = np.empty_like(e)
    for k, sys in enumerate(systems):
        mean, sd = (float(v) for v in targets[sys])
        mu, sigma = calibrate(mean, sd, shifts[k], lo, hi)
        latent[:, :, k] = mu + shifts[k][page_style][None, :] + sigma * e[:, :, k]
    rating = np.clip(np.rint(latent), lo, hi).astype(int)
    p, g, s = np.meshgrid(np.arange(n), np.arange(n_pages), np.arange(ns), indexing="ij")
    return pd.DataFrame({
        "study": study, "dataset": dataset,
        "participant": [f"P{first_id + i:03d}" for i in p.ravel()],
        "page": g.ravel() + 1,
        "system": np.array(systems)[s.ravel()],
        "style": np.array(styles)[page_style[g.ravel()]],
        "rating": rating.ravel(),
    })


def simulate(cfg: Mapping[str, Any]) -> pd.DataFrame:
    """The whole simulated study: every configured run, participants numbered across runs."""
    runs = cfg["runs"]
    streams = np.random.SeedSequence(int(cfg["seed"])).spawn(len(runs))
    parts, first = [], 1
    for seq, run in zip(streams, runs):
        n = int(run["participants"])
        parts.append(simulate_run(np.random.default_rng(seq), str(run["study"]), str(run["dataset"]), n, cfg, first))
        first += n
    return pd.concat(parts, ignore_index=True)


def target_gaps(ratings: pd.DataFrame, cfg: Mapping[str, Any]) -> pd.DataFrame:
    """Simulated mean and SD per study, dataset and system next to their targets."""
    g = ratings.groupby(["study", "dataset", "system"], sort=False)["rating"].agg(["mean", "std"]).reset_index()
    g["target_mean"] = [float(cfg["targets"][r.study][r.dataset][r.system][0]) for r in g.itertuples()]
    g["target_sd"] = [float(cfg["targets"][r.study][r.dataset][r.system][1]) for r in g.itertuples()]
    return g
