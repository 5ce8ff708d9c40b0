"""The report of a `kessel pipeline` work folder (src/app/pipeline_command.hpp's layout): the
high-fidelity mode, each stage's state, the optimization's errors, both runs' marginals
overlaid, then each run's own report. A stage that has not run is named, not an error."""
import json
import os

from kessel_report import InputError, figures, page
from kessel_report.posterior import read_posterior
from kessel_report.report import Figures, posterior_sections, write_page

MANIFEST = "kessel-pipeline.json"
STAGES = (("1-smc-geometric", "SMC on the geometric 0D model"),
          ("2-high-fidelity", "high-fidelity simulation at the MAP"),
          ("3-optimization", "optimization of the 0D model to the high-fidelity results"),
          ("4-smc-optimized", "SMC on the optimized 0D model"))
RUNS = (("1-smc-geometric", "geometric", "Run 1: SMC on the geometric 0D model"),
        ("4-smc-optimized", "optimized", "Run 2: SMC on the optimized 0D model"))


def _json(path):
    """The JSON document at path, or None if it is missing or unreadable."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def stage_state(folder):
    record = _json(os.path.join(folder, "stage.json"))
    if isinstance(record, dict) and record.get("status") == "done":
        return "done"
    if os.path.exists(os.path.join(folder, "WAITING")):
        return "waiting for the high-fidelity results (see WAITING in the folder)"
    if not os.path.isdir(folder) or not os.listdir(folder):
        return "not run"
    return "not finished"


def _pipeline_config(workdir):
    """The config that owns the folder (named by its manifest), if it can still be read."""
    manifest = _json(os.path.join(workdir, MANIFEST))
    path = manifest.get("config") if isinstance(manifest, dict) else None
    config = _json(path) if isinstance(path, str) else None
    return path, config if isinstance(config, dict) else {}


def high_fidelity(workdir, config):
    """(mode, surrogate model or None): from the optimization's errors, the stage-2 record or
    the owning config, whichever the folder has."""
    errors = _json(os.path.join(workdir, "3-optimization", "errors.json")) or {}
    record = _json(os.path.join(workdir, "2-high-fidelity", "stage.json")) or {}
    hf = config.get("high_fidelity", {}) if isinstance(config.get("high_fidelity"), dict) else {}
    mode = errors.get("high_fidelity_mode") or record.get("mode") or hf.get("mode")
    return mode, hf.get("model") if mode == "surrogate" else None


def _mode_html(mode, model):
    if mode == "surrogate":
        return page.paragraph(
            "SURROGATE: no 3D simulation was run. Stage 2 simulated a higher-fidelity 0D model "
            f"({model or 'high_fidelity.model'}) at the MAP in place of the 3D simulation; the "
            "optimized 0D model and run 2 are calibrated against that surrogate.", "banner")
    if mode in ("external", "command"):
        source = "a 3D job run outside kessel" if mode == "external" else "high_fidelity.command"
        return page.paragraph(f"High fidelity: results.json from {source}.")
    return page.paragraph("High-fidelity mode: unknown (no stage has recorded it yet).", "note")


def errors_section(workdir):
    html = page.heading(2, "0D model against the high-fidelity results (stage 3)")
    errors = _json(os.path.join(workdir, "3-optimization", "errors.json"))
    if not isinstance(errors, dict):
        return html + page.paragraph("Missing: 3-optimization/errors.json (stage 3 has not "
                                     "finished).", "missing")
    rows = []
    for model in ("geometric", "optimized"):
        e = errors.get(model, {})
        rows.append([f"{model} 0D"] + [page.number(100 * e[k]) if isinstance(e.get(k), (int, float))
                                       else "—" for k in ("epsilon_P_max", "epsilon_Q_max")]
                    + [e.get("caps", "—"), e.get("outlets", "—")])
    header = ["model", "ε_P,max (%)", "ε_Q,max (%)", "caps", "outlets"]
    return (html + page.table(header, rows)
            + page.paragraph("ε_P,max: the largest relative pressure error over the caps; "
                             "ε_Q,max: the largest relative flow error over the outlets, over "
                             "the cycle (paper section 3.1.2); high-fidelity mode "
                             f"{errors.get('high_fidelity_mode', '?')}."))


def _stages_html(workdir):
    rows, missing = [], []
    for name, what in STAGES:
        state = stage_state(os.path.join(workdir, name))
        rows.append([name, what, state])
        if state != "done":
            missing.append(name)
    html = page.heading(2, "Stages")
    html += page.table(["folder", "stage", "state"], rows, text_columns=(0, 1, 2))
    if missing:
        html += page.paragraph(f"Missing: {', '.join(missing)} — the pipeline stopped early or "
                               "is still running; this report shows what exists (rerun kessel "
                               "pipeline to continue).", "missing")
    return html


def _posteriors(workdir):
    """{run key: Posterior or the reason it is not there}."""
    found = {}
    for folder, key, _ in RUNS:
        path = os.path.join(workdir, folder, "posterior.h5")
        if not os.path.exists(path):
            found[key] = f"Missing: {folder}/posterior.h5 (this run has not finished)."
            continue
        try:
            found[key] = read_posterior(path)
        except InputError as e:
            found[key] = f"Unreadable: {e}"
    return found


def overlay_section(posteriors, figs):
    runs = [posteriors.get(key) for _, key, _ in RUNS]
    if any(isinstance(p, str) or p is None for p in runs):
        return ""
    if runs[0].parameters != runs[1].parameters:  # θ changed between the runs: no overlay
        return ""
    path, src = figs.file("overlay_marginals.png")
    labels = ("geometric 0D (run 1)", "optimized 0D (run 2)")
    figures.marginals_plot(list(zip(labels, (p.theta for p in runs))), runs[0].parameters, None,
                           runs[1].truth, path)
    return (page.heading(2, "Both runs: marginal posteriors")
            + page.figure(src, "Marginal posterior of each θ from the SMC on the geometric 0D "
                               "model and on the optimized 0D model (normalized histograms)"
                          + ("; the truth behind the synthetic data dashed."
                             if runs[1].truth is not None else ".")))


def workdir_report(workdir, out):
    if not os.path.exists(os.path.join(workdir, MANIFEST)) and not any(
            os.path.isdir(os.path.join(workdir, name)) for name, _ in STAGES):
        raise InputError(f"{workdir}: neither a posterior file nor a kessel pipeline work folder "
                         f"(no {MANIFEST})")
    config_path, config = _pipeline_config(workdir)
    mode, model = high_fidelity(workdir, config)
    os.makedirs(out, exist_ok=True)
    figs = Figures(out)
    body = _mode_html(mode, model) + page.definitions(
        [("work folder", os.path.abspath(workdir)), ("pipeline config", config_path or "?"),
         ("high-fidelity mode", mode or "unknown")])
    body += _stages_html(workdir) + errors_section(workdir)
    posteriors = _posteriors(workdir)
    body += overlay_section(posteriors, figs)
    for folder, key, title in RUNS:
        body += page.heading(2, f"{title} ({folder}/posterior.h5)")
        post = posteriors[key]
        body += page.paragraph(post, "missing") if isinstance(post, str) else \
            posterior_sections(post, figs, prefix=f"{key}_", level=3)
    name = os.path.basename(os.path.abspath(workdir))
    return write_page(out, f"kessel pipeline report: {name}", body)
