"""The report's figures, drawn with matplotlib's Agg backend; each function writes one PNG.

Marks: the MAP (red star, solid line) and, for synthetic data, the truth (black cross, dashed)."""
import math
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 (after the backend is chosen)
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from kessel_report.describe import unit  # noqa: E402

DPI = 100
MAP_COLOR, TRUTH_COLOR, DATA_COLOR = "tab:red", "black", "tab:orange"
RUN_COLORS = ("tab:blue", "tab:green")
# Above this many θ the pairs are shown as a correlation matrix: a d × d grid of panels would be
# too small to read.
CORNER_MAX = 12
# Scatter at most this many draws under the contours (resampled clouds repeat points anyway).
SCATTER_MAX = 3000

plt.rcParams.update({"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8,
                     "xtick.labelsize": 7, "ytick.labelsize": 7, "legend.fontsize": 7})


def _save(fig, path, tight=False):
    fig.savefig(path, dpi=DPI, bbox_inches="tight" if tight else None)
    plt.close(fig)


def _finite(values):
    values = np.asarray(values, dtype=float)
    return values[np.isfinite(values)]


def _limits(*arrays):
    """A padded range over every finite value given (the draws and the marks)."""
    values = np.concatenate([_finite(np.atleast_1d(a)) for a in arrays if a is not None] + [[]])
    if values.size == 0:
        return -1.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    pad = 0.05 * (hi - lo) if hi > lo else max(0.5 * abs(lo), 0.5)
    return lo - pad, hi + pad


def _bins(n):
    return int(np.clip(math.sqrt(max(n, 1)), 10, 40))


def _mark(values, k):
    return None if values is None or not np.isfinite(values[k]) else float(values[k])


def _legend_handles(has_map, has_truth, extra=()):
    handles = list(extra)
    if has_map:
        handles.append(Line2D([], [], color=MAP_COLOR, marker="*", ls="-", label="MAP"))
    if has_truth:
        handles.append(Line2D([], [], color=TRUTH_COLOR, marker="x", ls="--", label="truth"))
    return handles


def _smooth(h):
    """A 3 × 3 binomial blur: the contours of a few hundred draws are ragged otherwise."""
    k = (0.25, 0.5, 0.25)
    p = np.pad(h, 1)
    p = k[0] * p[:-2] + k[1] * p[1:-1] + k[2] * p[2:]
    return k[0] * p[:, :-2] + k[1] * p[:, 1:-1] + k[2] * p[:, 2:]


def _density_levels(h, fractions=(0.9, 0.5)):
    """Increasing densities whose super-level sets hold these fractions of the draws."""
    flat = np.sort(h.ravel())[::-1]
    total = flat.sum()
    if total <= 0:
        return []
    cum = np.cumsum(flat) / total
    levels = {float(flat[min(int(np.searchsorted(cum, f)), flat.size - 1)]) for f in fractions}
    return sorted(level for level in levels if level > 0)


def _pair(ax, x, y, xlim, ylim):
    step = max(1, len(x) // SCATTER_MAX)
    ax.scatter(x[::step], y[::step], s=2, c="0.55", alpha=0.35, linewidths=0, rasterized=True)
    h, xe, ye = np.histogram2d(x, y, bins=_bins(len(x)), range=[xlim, ylim])
    h = _smooth(h)
    levels = _density_levels(h)
    if levels and h.max() > levels[0]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ax.contour(0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1]), h.T, levels=levels,
                       colors=RUN_COLORS[0], linewidths=0.9)


def _diagonal(ax, x, lim, map_value, truth_value):
    ax.hist(x, bins=_bins(len(x)), range=lim, color=RUN_COLORS[0], alpha=0.6, histtype="stepfilled")
    if map_value is not None:
        ax.axvline(map_value, color=MAP_COLOR, lw=1.2)
    if truth_value is not None:
        ax.axvline(truth_value, color=TRUTH_COLOR, lw=1.2, ls="--")
    ax.set_yticks([])


def _corner_panel(ax, theta, i, j, lims, map_theta, truth):
    if i == j:
        _diagonal(ax, theta[:, i], lims[i], _mark(map_theta, i), _mark(truth, i))
        return
    _pair(ax, theta[:, j], theta[:, i], lims[j], lims[i])
    if map_theta is not None:
        ax.plot(map_theta[j], map_theta[i], marker="*", color=MAP_COLOR, ms=9, ls="none")
    if truth is not None and np.isfinite([truth[j], truth[i]]).all():
        ax.plot(truth[j], truth[i], marker="x", color=TRUTH_COLOR, ms=7, mew=1.5, ls="none")
    ax.set_ylim(lims[i])


def corner_plot(theta, names, map_theta, truth, path):
    """1-D marginals on the diagonal, the 50 % and 90 % highest-density contours of every pair
    below it, of equal-weight draws theta (n, d)."""
    d = len(names)
    panel = 2.2 if d <= 3 else max(1.3, 8.5 / d + 0.6)
    fig, axes = plt.subplots(d, d, figsize=(panel * d + 0.8, panel * d + 0.6), squeeze=False)
    lims = [_limits(theta[:, k], _mark(map_theta, k), _mark(truth, k)) for k in range(d)]
    for i in range(d):
        for j in range(d):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            _corner_panel(ax, theta, i, j, lims, map_theta, truth)
            ax.set_xlim(lims[j])
            if i == d - 1:
                ax.set_xlabel(names[j])
                ax.tick_params(axis="x", labelrotation=45)
            else:
                ax.set_xticklabels([])
            if j == 0 and i > 0:
                ax.set_ylabel(names[i])
            elif j > 0:
                ax.set_yticklabels([])
    handles = _legend_handles(map_theta is not None, truth is not None,
                              [Line2D([], [], color=RUN_COLORS[0], label="posterior")])
    fig.legend(handles=handles, loc="upper right")
    fig.subplots_adjust(left=0.9 / (panel * d + 0.8) + 0.04, bottom=1.0 / (panel * d + 0.6) + 0.04,
                        right=0.98, top=0.97, wspace=0.08, hspace=0.08)
    _save(fig, path, tight=True)


def marginals_plot(runs, names, map_theta, truth, path):
    """One histogram per θ_k of each run in runs [(label, theta (n, d))], overlaid and
    normalized (the marks apply to every run: the truth behind the data, one MAP)."""
    d = len(names)
    ncols = min(4, d)
    nrows = math.ceil(d / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows + 0.4), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= d:
            ax.axis("off")
            continue
        lim = _limits(*[theta[:, k] for _, theta in runs], _mark(map_theta, k), _mark(truth, k))
        for (label, theta), color in zip(runs, RUN_COLORS):
            ax.hist(theta[:, k], bins=_bins(len(theta)), range=lim, density=True, histtype="step",
                    lw=1.4, color=color, label=label)
        if _mark(map_theta, k) is not None:
            ax.axvline(map_theta[k], color=MAP_COLOR, lw=1.2)
        if _mark(truth, k) is not None:
            ax.axvline(truth[k], color=TRUTH_COLOR, lw=1.2, ls="--")
        ax.set_xlim(lim)
        ax.set_yticks([])
        ax.set_xlabel(names[k])
    handles = [Line2D([], [], color=c, label=label) for (label, _), c in zip(runs, RUN_COLORS)]
    fig.legend(handles=_legend_handles(map_theta is not None, truth is not None, handles),
               loc="upper center", ncol=4)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (2.4 * nrows + 0.4)))
    _save(fig, path)


def correlation_plot(theta, names, path):
    """The posterior correlation matrix of θ (in place of the pairs when d > CORNER_MAX)."""
    d = len(names)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.atleast_2d(np.corrcoef(theta, rowvar=False))
    size = max(4.0, 0.28 * d + 2.0)
    fig, ax = plt.subplots(figsize=(size + 1.0, size))
    image = ax.imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
    ax.set_xticks(range(d), names, rotation=90)
    ax.set_yticks(range(d), names)
    fig.colorbar(image, ax=ax, label="correlation")
    fig.tight_layout()
    _save(fig, path)


def _grid(count, ncols, width, height):
    ncols = min(ncols, count)
    nrows = math.ceil(count / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)
    for ax in axes.flat[count:]:
        ax.axis("off")
    return fig, axes.flat[:count]


def scalar_predictive_plot(names, observed, sigma, predictive, path):
    """Per scalar observable: the posterior predictive's histogram, the observation and ±σ."""
    fig, axes = _grid(len(names), 3, 3.8, 2.6)
    for k, ax in enumerate(axes):
        y, s, pred = float(observed[k]), float(sigma[k]), _finite(predictive[:, k])
        lim = _limits(pred, y - 2 * s, y + 2 * s)
        ax.hist(pred, bins=_bins(pred.size), range=lim, color=RUN_COLORS[0], alpha=0.6,
                histtype="stepfilled", label="posterior predictive")
        ax.axvline(y, color=DATA_COLOR, lw=1.8, label="observed")
        for edge in (y - s, y + s):
            ax.axvline(edge, color=DATA_COLOR, lw=1.2, ls="--", label="± σ" if edge < y else None)
        ax.set_xlim(lim)
        ax.set_yticks([])
        ax.set_title(names[k])
        ax.set_xlabel(unit(names[k]))
    axes[0].legend(loc="upper left")
    fig.tight_layout()
    _save(fig, path)


def _waveform_panel(ax, w):
    pred = w.predictive[np.isfinite(w.predictive).all(axis=1)]
    if len(pred):
        q05, q50, q95 = np.percentile(pred, [5, 50, 95], axis=0)
        if len(w.times) > 1:
            ax.fill_between(w.times, q05, q95, color=RUN_COLORS[0], alpha=0.3,
                            label="predictive 5–95 %")
            ax.plot(w.times, q50, color=RUN_COLORS[0], lw=1.2, label="predictive median")
        else:
            ax.errorbar(w.times, q50, yerr=[q50 - q05, q95 - q50], fmt="s", color=RUN_COLORS[0],
                        label="predictive median, 5–95 %")
    ax.errorbar(w.times, w.observed, yerr=w.sigma, fmt="o", ms=3, capsize=2, color=DATA_COLOR,
                label="observed ± σ")
    ax.set_title(w.variable)
    ax.set_xlabel("t (s from the cycle's start)")
    ax.set_ylabel(unit(w.variable))


def waveform_plot(waveforms, path):
    """Per waveform: the predictive's 5–95 % band over the cycle, the data with ± σ."""
    fig, axes = _grid(len(waveforms), 2, 5.6, 3.4)
    for ax, w in zip(axes, waveforms):
        _waveform_panel(ax, w)
    axes[0].legend(loc="best")
    fig.tight_layout()
    _save(fig, path)


def stages_plot(stages, particles, path):
    """ζ and β, ESS, acceptance, MCMC steps, evaluations and the log-evidence per SMC stage."""
    s = np.arange(len(stages["zeta"]))
    fig, axes = plt.subplots(2, 3, figsize=(12, 5.6))
    ax = axes[0, 0]
    ax.plot(s, stages["zeta"], "o-", ms=3, label="ζ (tempering)")
    if "beta" in stages and not np.all(stages["beta"] == 1):
        ax.plot(s, stages["beta"], "s-", ms=3, label="β (fidelity)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(loc="lower right")
    ax.set_title("tempering exponents")
    axes[0, 1].plot(s, stages["ess"], "o-", ms=3)
    if particles:
        axes[0, 1].axhline(particles, color="0.5", ls=":", label=f"N = {particles}")
        axes[0, 1].legend(loc="lower right")
    axes[0, 1].set_title("ESS after reweighting")
    axes[0, 2].plot(s, stages["acceptance_rate"], "o-", ms=3)
    axes[0, 2].set_ylim(-0.05, 1.05)
    axes[0, 2].set_title("MCMC acceptance rate")
    axes[1, 0].bar(s, stages["mcmc_steps"], color="0.5")
    axes[1, 0].set_title("MCMC steps")
    _evaluations_panel(axes[1, 1], s, stages)
    axes[1, 2].plot(s, np.cumsum(stages["log_evidence_increment"]), "o-", ms=3)
    axes[1, 2].set_title("log-evidence up to the stage")
    for ax in axes.flat:
        ax.set_xlabel("stage")
    fig.tight_layout()
    _save(fig, path)


def _evaluations_panel(ax, s, stages):
    series = [("evaluations", "full ℓ", RUN_COLORS[0]),
              ("surrogate_evaluations", "surrogate ℓ̃", RUN_COLORS[1]),
              ("failed_evaluations", "failed", MAP_COLOR)]
    series = [x for x in series if x[0] in stages]
    width = 0.8 / len(series)
    for k, (key, label, color) in enumerate(series):
        offset = (k - (len(series) - 1) / 2) * width
        ax.bar(s + offset, stages[key], width, color=color, label=label)
    ax.legend(loc="best")
    ax.set_title("likelihood evaluations")
