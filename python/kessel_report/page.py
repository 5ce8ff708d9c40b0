"""HTML pieces of the report: one self-contained page, its style inline, images by relative path."""
import html
import json
import math
import numbers

CSS = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1250px; padding: 0 1em;
       color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.3em; border-bottom: 1px solid #ccc; margin-top: 1.6em; }
h3 { font-size: 1.1em; margin-top: 1.3em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.text, th.text { text-align: left; }
figure { margin: 0.8em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #555; }
pre { background: #f7f7f7; border: 1px solid #ddd; padding: 0.6em; overflow-x: auto;
      font-size: 0.8em; }
.banner { border: 2px solid #c0392b; background: #fdecea; padding: 0.7em 1em; font-weight: bold; }
.note { border-left: 4px solid #e0a800; background: #fff8e1; padding: 0.4em 0.8em; }
.missing { color: #c0392b; font-weight: bold; }
"""


def esc(value):
    return html.escape(str(value))


def number(x, digits=4):
    """Fixed point for everyday magnitudes, else scientific; '—' for a missing value."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, numbers.Integral) and not isinstance(x, bool):
        return str(x)
    x = float(x)
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0 or 1e-3 <= abs(x) < 1e5:
        return f"{x:.{digits}f}"
    return f"{x:.{digits - 1}e}"


def table(header, rows, text_columns=(0,)):
    """A table; columns in text_columns are left-aligned text, the others numbers as given."""
    def cell(tag, k, value):
        cls = ' class="text"' if k in text_columns else ""
        return f"<{tag}{cls}>{esc(value)}</{tag}>"
    head = "".join(cell("th", k, h) for k, h in enumerate(header))
    body = "".join("<tr>" + "".join(cell("td", k, v) for k, v in enumerate(r)) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>\n"


def definitions(pairs):
    """A table of (name, value) rows."""
    rows = "".join(f'<tr><th class="text">{esc(k)}</th><td class="text">{esc(v)}</td></tr>'
                   for k, v in pairs)
    return f"<table><tbody>{rows}</tbody></table>\n"


def figure(src, caption):
    return (f'<figure><img src="{esc(src)}" alt="{esc(caption)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>\n")


def heading(level, text):
    return f"<h{level}>{esc(text)}</h{level}>\n"


def paragraph(text, cls=None):
    return f'<p class="{cls}">{esc(text)}</p>\n' if cls else f"<p>{esc(text)}</p>\n"


def details(summary, inner_html):
    """A collapsed block (HTML's own, no script) for long tables."""
    return f"<details><summary>{esc(summary)}</summary>\n{inner_html}</details>\n"


def _filled(words, pad, width):
    """Comma-separated words, as many on a line as fit."""
    lines, line = [], pad
    for k, word in enumerate(words):
        item = word + ("," if k + 1 < len(words) else "")
        if line.strip() and len(line) + 1 + len(item) > width:
            lines.append(line)
            line = pad
        line += (" " if line.strip() else "") + item
    return "\n".join(lines + [line])


def json_text(value, indent=0, before=0, width=96):
    """JSON indented by level, but a list or object that fits on its line kept on one line
    (a config's value lists and priors stay readable); before: the line's text before it."""
    flat = json.dumps(value, ensure_ascii=False)
    if not isinstance(value, (dict, list)) or indent + before + len(flat) <= width:
        return flat
    pad = " " * (indent + 2)
    if isinstance(value, list) and not any(isinstance(v, (dict, list)) for v in value):
        words = [json.dumps(v) for v in value]
        return "[\n" + _filled(words, pad, width) + "\n" + " " * indent + "]"
    if isinstance(value, list):
        items = [pad + json_text(v, indent + 2, 0, width) for v in value]
        close = "]"
    else:
        keys = [json.dumps(k, ensure_ascii=False) + ": " for k in value]
        items = [pad + k + json_text(v, indent + 2, len(k), width)
                 for k, v in zip(keys, value.values())]
        close = "}"
    return ("[" if close == "]" else "{") + "\n" + ",\n".join(items) + "\n" + " " * indent + close


def preformatted(text):
    return f"<pre>{esc(text)}</pre>\n"


def document(title, body):
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            f"{heading(1, title)}{body}</body>\n</html>\n")
