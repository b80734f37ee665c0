"""The markup every HTML report shares: the inline style sheet, escaping and tables (one module below the
report writers, so that each of them, and the comparison report that embeds the others' sections, can use
it without importing one another)."""

from __future__ import annotations

import html

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 72em;
       color: #1b1b1b; line-height: 1.4; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.8em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
th, td { padding: 0.2em 0.7em; border-bottom: 1px solid #e4e4e4; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
.verdict { display: inline-block; padding: 0.3em 0.9em; border-radius: 4px; font-weight: bold; }
.pass { background: #d9f2d9; color: #14521a; } .fail { background: #f8d7da; color: #7a1620; }
.none { background: #eee; color: #444; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.85em; white-space: pre-wrap; }
.note { color: #555; font-size: 0.9em; }
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _table(header, rows, left=2) -> str:
    def cells(row, tag):
        return "".join(f'<{tag} class="l">{_e(c)}</{tag}>' if i < left else f"<{tag}>{_e(c)}</{tag}>"
                       for i, c in enumerate(row))
    body = "".join(f"<tr>{cells(r, 'td')}</tr>" for r in rows)
    return f"<table><thead><tr>{cells(header, 'th')}</tr></thead><tbody>{body}</tbody></table>"
