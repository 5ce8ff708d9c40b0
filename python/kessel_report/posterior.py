"""Reads a kessel posterior file (the layout of src/io/posterior_file.hpp) into numpy arrays."""
import json
from dataclasses import dataclass

import h5py
import numpy as np

from kessel_report import InputError

STAGE_VARIABLES = ("zeta", "beta", "ess", "acceptance_rate", "mcmc_steps", "evaluations",
                   "surrogate_evaluations", "failed_evaluations", "screened",
                   "log_evidence_increment")


@dataclass
class Waveform:
    """One waveform observation over the cycle and its posterior predictive."""
    variable: str
    times: np.ndarray       # s from the cycle's start
    observed: np.ndarray
    sigma: np.ndarray
    predictive: np.ndarray  # (draws of all chains, times)


@dataclass
class Posterior:
    """A posterior file's contents; arrays are (draws, ·) / (particles, ·), the chains (independent
    SMC runs) one after the other."""
    path: str
    parameters: list            # θ names: "RCR_0", "RCR_0.Rp", "J0.R_poiseuille[1]"
    chains: int                 # K
    theta: np.ndarray           # (K·n, d) equal-weight draws at ζ = 1
    log_likelihood: np.ndarray  # (K·n,)
    log_prior: np.ndarray       # (K·n,)
    particle_theta: np.ndarray  # (K·N, d) every run's final weighted cloud, or None
    particle_log_posterior: np.ndarray  # (K·N,) ℓ + log prior, or None (older files)
    observables: list           # "max:pressure:INFLOW:branch0_seg0", "waveform:flow:…@0.25"
    observed: np.ndarray        # (m,)
    sigma: np.ndarray           # (m,)
    predictive: np.ndarray      # (K·n, m)
    waveforms: list             # of Waveform
    stages: dict                # STAGE_VARIABLES name → (S,) array of the first run
    stage_totals: dict          # STAGE_VARIABLES name → the sum over every run's stages
    diagnostics: dict           # the diagnostics group's arrays (R̂, ESS, MCSE, log Z per run), or {}
    attributes: dict            # the root attributes, strings decoded
    config: dict                # the resolved config

    @property
    def synthetic(self):
        return self.attributes.get("synthetic_data") == "true"

    @property
    def truth(self):
        """θ behind synthetic data (NaN where the data model has no value), or None."""
        text = self.attributes.get("truth")
        if not self.synthetic or not text:
            return None
        return np.array([np.nan if v is None else v for v in json.loads(text)], dtype=float)

    def map_theta(self):
        """θ of the particle with the highest log posterior (that of the _map.json model), or,
        for a file without the particles' prior, of the best draw; None if every one failed."""
        if self.particle_log_posterior is not None:
            values, thetas = self.particle_log_posterior, self.particle_theta
        else:
            values, thetas = self.log_likelihood + self.log_prior, self.theta
        best = int(np.argmax(values))
        return thetas[best] if np.isfinite(values[best]) else None


def _decode(value):
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _decode(value[()])
    if isinstance(value, np.generic):
        return value.item()
    return value


def _names(dataset):
    return [_decode(v) for v in dataset[()]]


def _optional(f, path):
    return f[path][()] if path in f else None


def _waveforms(f):
    found, w = [], 0
    while f"observed_data/waveform_{w}" in f:
        observed = f[f"observed_data/waveform_{w}"]
        found.append(Waveform(
            variable=_decode(observed.attrs.get("variable", f"waveform {w}")),
            times=f[f"observed_data/time_{w}"][()],
            observed=observed[()],
            sigma=f[f"observed_data/waveform_{w}_sigma"][()],
            predictive=_pooled(f[f"posterior_predictive/waveform_{w}"][()])))
        w += 1
    return found


def _pooled(array):
    """(chain, draw, ·) → (chain·draw, ·); (chain, draw) → (chain·draw,)."""
    return array.reshape((-1,) + array.shape[2:])


def _particle_log_posterior(f):
    prior = _optional(f, "smc_particles/log_prior")
    likelihood = _optional(f, "smc_particles/log_likelihood")
    return None if prior is None or likelihood is None else (likelihood + prior).reshape(-1)


def _particle_theta(f, d):
    theta = _optional(f, "smc_particles/theta")
    return None if theta is None else theta.reshape(-1, d)


def _stages(f):
    """The first run's stages (NaN padding dropped) and the totals over every run."""
    first, totals = {}, {}
    for k in STAGE_VARIABLES:
        if f"smc_stages/{k}" not in f:
            continue
        table = np.atleast_2d(f[f"smc_stages/{k}"][()].astype(float))
        row = table[0]
        first[k] = row[~np.isnan(row)]
        totals[k] = float(np.nansum(table))
    return first, totals


def _diagnostics(f):
    if "diagnostics" not in f:
        return {}
    return {k: v[()] for k, v in f["diagnostics"].items() if k not in ("chain", "parameter")}


def _read(f, path):
    attributes = {k: _decode(v) for k, v in f.attrs.items()}
    try:
        config = json.loads(attributes.get("config", "{}"))
    except json.JSONDecodeError:
        config = {}
    parameters = _names(f["posterior/parameter"])
    stages, totals = _stages(f)
    return Posterior(
        path=path,
        parameters=parameters,
        chains=int(f["posterior/theta"].shape[0]),
        theta=_pooled(f["posterior/theta"][()]),
        log_likelihood=_pooled(f["sample_stats/log_likelihood"][()]),
        log_prior=_pooled(f["sample_stats/log_prior"][()]),
        particle_theta=_particle_theta(f, len(parameters)),
        particle_log_posterior=_particle_log_posterior(f),
        observables=_names(f["observed_data/observable"]),
        observed=f["observed_data/y"][()],
        sigma=f["observed_data/sigma"][()],
        predictive=_pooled(f["posterior_predictive/y"][()]),
        waveforms=_waveforms(f),
        stages=stages,
        stage_totals=totals,
        diagnostics=_diagnostics(f),
        attributes=attributes,
        config=config if isinstance(config, dict) else {})


def read_posterior(path):
    """The posterior file at path; InputError if it is not one."""
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise InputError(f"{path}: not a readable HDF5 file ({e})") from None
    with f:
        for group in ("posterior", "sample_stats", "observed_data", "posterior_predictive"):
            if group not in f:
                raise InputError(f"{path}: not a kessel posterior file (no group '{group}')")
        try:
            return _read(f, path)
        except (KeyError, IndexError, ValueError) as e:
            raise InputError(f"{path}: not a kessel posterior file ({e})") from None
