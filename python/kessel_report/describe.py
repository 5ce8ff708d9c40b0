"""Words for what the numbers are: each θ_k's meaning and prior from the resolved config, the
units of an observable. Units are svZeroDSolver's cgs: pressure dyn/cm², flow cm³/s."""


def _number(x):
    return "−∞" if x is None else f"{x:g}".replace("-", "−")


def prior_text(prior):
    """U(a, b), N(μ, σ²) or N(μ, σ²) on [a, b] (a missing bound is ∓∞)."""
    if not isinstance(prior, dict):
        return "?"
    kind = prior.get("type", "uniform")
    if kind == "uniform":
        return f"U({_number(prior.get('lower'))}, {_number(prior.get('upper'))})"
    normal = f"N({_number(prior.get('mean'))}, {_number(prior.get('sd'))}²)"
    if kind == "normal":
        return normal
    lower, upper = prior.get("lower"), prior.get("upper")
    return f"{normal} on [{_number(lower)}, {'∞' if upper is None else _number(upper)}]"


def _object_form(params):
    """The paper's form: one θ per group of RCR outlets (section 3.2.1)."""
    kind, groups, priors = params.get("kind"), params.get("groups", []), params.get("prior", [])
    rows = []
    for k, group in enumerate(groups):
        outlets = ", ".join(group)
        if kind == "log_total_resistance":
            meaning = f"ln(Rp + Rd) of {outlets} (Rd/Rp and τ = Rd·C held at the file's values)"
        else:
            meaning = f"ln of the scale of Rp and Rd of {outlets}: R = R_file·e^θ (dimensionless)"
        prior = priors[k] if isinstance(priors, list) and k < len(priors) else priors
        rows.append((meaning, prior_text(prior)))
    return rows


def _list_form(entries):
    rows = []
    for e in entries:
        blocks = ", ".join(e.get("blocks") or [e.get("block", "?")])
        name = "Rp + Rd" if e.get("name") == "Rp+Rd" else e.get("name", "?")
        transform = e.get("transform", "identity")
        if transform == "log":
            meaning = f"ln({name}) of {blocks}, {name} in cgs units"
        elif transform == "log_scale":
            meaning = (f"ln of the scale of {name} of {blocks}: value = file value·e^θ "
                       "(dimensionless)")
        else:
            meaning = f"{name} of {blocks} in cgs units"
        rows.append((meaning, prior_text(e.get("prior"))))
    return rows


def parameter_rows(config, count):
    """(meaning, prior) of each of the count θ_k, from the config's "parameters"."""
    params = config.get("parameters")
    if isinstance(params, dict):
        rows = _object_form(params)
    elif isinstance(params, list):
        rows = _list_form(params)
    else:
        rows = []
    return (rows + [("?", "?")] * count)[:count]


def unit(variable):
    """The unit of a variable ("pressure:…" or "flow:…", also "max:pressure:…")."""
    for part in variable.split(":")[:2]:
        if part == "pressure":
            return "dyn/cm²"
        if part == "flow":
            return "cm³/s"
    return ""
