"""Assembles the report of a posterior file or of a pipeline work folder: report.html, and its
figures in the folder report/ beside it."""
import os

import numpy as np

from kessel_report import figures, page
from kessel_report.describe import parameter_rows
from kessel_report.posterior import read_posterior

PAGE = "report.html"
FIGURES = "report"


class Figures:
    """The page's figure folder, emptied of earlier PNGs so that none lingers undrawn."""

    def __init__(self, out):
        self.dir = os.path.join(out, FIGURES)
        os.makedirs(self.dir, exist_ok=True)
        for name in os.listdir(self.dir):
            if name.endswith(".png"):
                os.remove(os.path.join(self.dir, name))

    def file(self, name):
        """(the path to draw into, the page's src for it)"""
        return os.path.join(self.dir, name), f"{FIGURES}/{name}"


def _data_text(post):
    obs = post.config.get("observations", {})
    if not post.synthetic:
        return f"measured values{' from ' + obs['data'] if obs.get('data') else ''}"
    source = obs.get("from_model")
    origin = f"the model {source}" if isinstance(source, str) else "the model's own values"
    snr = post.attributes.get("snr")
    snr = f"{snr:g}" if isinstance(snr, (int, float)) else "?"
    return f"synthetic, from {origin}; σ = |y|/√SNR with SNR {snr} where not given"


def overview(post):
    smc = post.config.get("smc", {})
    attributes = post.attributes
    pairs = [("posterior file", post.path), ("kessel", attributes.get("kessel_version", "?")),
             ("model", post.config.get("model", "?")), ("data", _data_text(post)),
             ("θ", f"{len(post.parameters)} parameter(s)"),
             ("observed values", len(post.observables)),
             ("particles N", smc.get("particles", len(post.theta))),
             ("independent runs (chains)", post.chains),
             ("equal-weight draws", len(post.theta)),
             ("SMC stages (first run)", len(post.stages.get("zeta", []))),
             ("log-evidence", _evidence_text(post)),
             ("seed", attributes.get("seed", "?"))]
    if "evaluations" in post.stage_totals:
        pairs.append(("likelihood evaluations", f"{int(post.stage_totals['evaluations'])} "
                      f"({int(post.stage_totals['failed_evaluations'])} failed)"))
    for key in ("pipeline_run", "high_fidelity_mode"):
        if key in attributes:
            pairs.append((key.replace("_", " "), attributes[key]))
    return page.definitions(pairs)


def _evidence_text(post):
    """log Z ± its standard error, and each run's."""
    text = page.number(post.attributes.get("log_evidence"))
    se = post.attributes.get("log_evidence_se")
    if se is not None:
        text += f" ± {page.number(se)}"
    runs = post.diagnostics.get("log_evidence")
    if runs is not None and len(runs) > 1:
        text += " (runs: " + ", ".join(page.number(v) for v in runs) + ")"
    return text


def summary_table(post):
    """Per θ_k: what it is, its prior, mean, sd, 5/50/95 %, MAP, truth, and the diagnostics R̂,
    bulk and tail ESS and the Monte-Carlo standard error of the mean where the file has them."""
    meanings = parameter_rows(post.config, len(post.parameters))
    map_theta, truth = post.map_theta(), post.truth
    rows = []
    for k, name in enumerate(post.parameters):
        x = post.theta[:, k]
        q05, q50, q95 = np.percentile(x, [5, 50, 95])
        row = [name, *meanings[k], x.mean(), x.std(ddof=1) if len(x) > 1 else 0.0, q05, q50, q95,
               None if map_theta is None else map_theta[k]]
        if truth is not None:
            row.append(truth[k])
        row += [post.diagnostics[key][k] for key, _ in DIAGNOSTIC_COLUMNS if key in post.diagnostics]
        rows.append([row[0], row[1], row[2]] + [page.number(v) for v in row[3:]])
    header = ["θ", "meaning", "prior", "mean", "sd", "5 %", "50 %", "95 %", "MAP"]
    if truth is not None:
        header.append("truth")
    header += [label for key, label in DIAGNOSTIC_COLUMNS if key in post.diagnostics]
    return page.table(header, rows, text_columns=(0, 1, 2))


DIAGNOSTIC_COLUMNS = (("rhat", "R̂"), ("ess_bulk", "ESS bulk"), ("ess_tail", "ESS tail"),
                      ("mcse_mean", "MCSE mean"))


def pairs_section(post, figs, prefix, level):
    d = len(post.parameters)
    map_theta, truth = post.map_theta(), post.truth
    marks = "the MAP (red star)"
    if truth is not None:
        marks += " and the truth (black cross, dashed)"
    if d <= figures.CORNER_MAX:
        path, src = figs.file(f"{prefix}corner.png")
        figures.corner_plot(post.theta, post.parameters, map_theta, truth, path)
        caption = (f"Posterior of θ from {len(post.theta)} equal-weight draws: marginals on the "
                   f"diagonal, 50 % and 90 % highest-density contours of every pair; {marks}.")
        return page.heading(level, "Posterior: corner plot") + page.figure(src, caption)
    path, src = figs.file(f"{prefix}marginals.png")
    figures.marginals_plot([("posterior", post.theta)], post.parameters, map_theta, truth, path)
    corr_path, corr_src = figs.file(f"{prefix}correlation.png")
    figures.correlation_plot(post.theta, post.parameters, corr_path)
    return (page.heading(level, "Posterior: marginals and correlations")
            + page.paragraph(f"{d} parameters: more than {figures.CORNER_MAX}, so the pairs are "
                             "shown as their correlation matrix.")
            + page.figure(src, f"Marginal posteriors with {marks}.")
            + page.figure(corr_src, "Posterior correlation matrix of θ."))


def _scalar_indices(post):
    return [k for k, name in enumerate(post.observables) if not name.startswith("waveform:")]


def predictive_table(post, indices):
    rows = []
    for k in indices:
        pred = post.predictive[:, k]
        pred = pred[np.isfinite(pred)]
        y, s = post.observed[k], post.sigma[k]
        mean = pred.mean() if pred.size else float("nan")
        q05, q95 = np.percentile(pred, [5, 95]) if pred.size else (float("nan"),) * 2
        values = (y, s, mean, q05, q95, (mean - y) / s)
        rows.append([post.observables[k]] + [page.number(v) for v in values])
    header = ["observable", "observed y", "σ", "predictive mean", "5 %", "95 %", "(mean − y)/σ"]
    return page.table(header, rows)


def predictive_section(post, figs, prefix, level):
    html = page.heading(level, "Posterior predictive against the data")
    failed = int((~np.isfinite(post.predictive).all(axis=1)).sum())
    if failed:
        html += page.paragraph(f"{failed} draw(s) have no predictive (a failed solve): left out.",
                               "note")
    scalars = _scalar_indices(post)
    if scalars:
        path, src = figs.file(f"{prefix}predictive.png")
        figures.scalar_predictive_plot([post.observables[k] for k in scalars],
                                       post.observed[scalars], post.sigma[scalars],
                                       post.predictive[:, scalars], path)
        html += page.figure(src, "Posterior predictive of each observed statistic (histogram) "
                                 "with the observation (orange line) and ± σ (dashed); pressure "
                                 "in dyn/cm², flow in cm³/s.")
        html += predictive_table(post, scalars)
    if post.waveforms:
        path, src = figs.file(f"{prefix}waveforms.png")
        figures.waveform_plot(post.waveforms, path)
        html += page.figure(src, "Waveform observations: the 5–95 % band and median of the "
                                 "posterior predictive over the cycle, the data with ± σ error "
                                 "bars.")
        samples = sorted(set(range(len(post.observables))) - set(scalars))
        html += page.details(f"Every waveform sample ({len(samples)})",
                             predictive_table(post, samples))
    return html


def stages_section(post, figs, prefix, level):
    html = page.heading(level, "SMC stages")
    stages = post.stages
    if "zeta" not in stages or len(stages["zeta"]) == 0:
        return html + page.paragraph("The file records no stages.", "note")
    path, src = figs.file(f"{prefix}stages.png")
    smc = post.config.get("smc", {})
    per_run = smc["particles"] // smc.get("runs", 1) if "particles" in smc else None
    figures.stages_plot(stages, per_run, path)
    html += page.figure(src, "Per stage: the tempering exponents ζ (and β of multifidelity "
                             "tempering), the ESS after reweighting, the MCMC acceptance rate and "
                             "steps, the likelihood evaluations and the log-evidence so far.")
    columns = [("zeta", "ζ"), ("beta", "β"), ("ess", "ESS"), ("acceptance_rate", "acceptance"),
               ("mcmc_steps", "MCMC steps"), ("evaluations", "evaluations"),
               ("surrogate_evaluations", "surrogate"), ("screened", "screened out"),
               ("failed_evaluations", "failed"), ("log_evidence_increment", "Δ log Z")]
    columns = [c for c in columns if c[0] in stages]
    rows = [[s] + [page.number(stages[key][s].item()) for key, _ in columns]
            for s in range(len(stages["zeta"]))]
    html += page.table(["stage"] + [label for _, label in columns], rows, text_columns=())
    note = " (the first run's stages)" if post.chains > 1 else ""
    return html + page.paragraph(f"log-evidence log Z = {_evidence_text(post)}{note}")


def posterior_sections(post, figs, prefix="", level=2):
    """Everything the report shows of one posterior file, as HTML."""
    html = overview(post)
    warnings = [w for w in str(post.attributes.get("warnings", "")).splitlines() if w.strip()]
    for w in warnings:
        html += page.paragraph("warning: " + w, "note")
    html += page.heading(level, "Summary") + summary_table(post)
    html += pairs_section(post, figs, prefix, level)
    html += predictive_section(post, figs, prefix, level)
    html += stages_section(post, figs, prefix, level)
    html += page.heading(level, "Resolved config")
    html += page.preformatted(page.json_text(post.config))
    return html


def write_page(out, title, body):
    """report.html in out, replaced in one step (a reader never sees half a page)."""
    path = os.path.join(out, PAGE)
    with open(path + ".tmp", "w", encoding="utf-8") as f:
        f.write(page.document(title, body))
    os.replace(path + ".tmp", path)
    return path


def posterior_report(path, out):
    post = read_posterior(path)
    os.makedirs(out, exist_ok=True)
    body = posterior_sections(post, Figures(out))
    return write_page(out, f"kessel posterior report: {os.path.basename(path)}", body)
