"""The markup of the reports: a document as a list of blocks, rendered as GitHub-flavoured
Markdown or as one self-contained HTML page (images embedded), so that both say the same thing.

A block is a tuple: :func:`heading`, :func:`paragraph`, :func:`table`, :func:`code`,
:func:`image`, ``("list", items)`` or :data:`CONTENTS` (the table of contents of the level-2 and
level-3 headings, linked by the anchors GitHub makes, :func:`slug`).  Text between backticks is
inline code (``<code>`` in the HTML).  :mod:`.document` builds the blocks of a design review.

Examples
--------
>>> blocks = [heading(1, "Report"), CONTENTS, heading(2, "Gain error"), paragraph("`W` ok")]
>>> print(render_markdown(blocks))
# Report
<BLANKLINE>
**Contents**
<BLANKLINE>
- [Gain error](#gain-error)
<BLANKLINE>
## Gain error
<BLANKLINE>
`W` ok
<BLANKLINE>
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

__all__ = ["heading", "paragraph", "table", "code", "image", "CONTENTS", "slug",
           "render_markdown", "render_html"]


def heading(level: int, text: str) -> tuple:
    """A heading of ``level`` (1: the title)."""
    return ("h", level, text)


def paragraph(text: str) -> tuple:
    """A paragraph (```x``` is inline code)."""
    return ("p", text)


def table(header, rows) -> tuple:
    """A table: the header and rows of cells (made strings)."""
    return ("table", list(header), [[str(v) for v in r] for r in rows])


def code(text: str) -> tuple:
    """A block of preformatted text."""
    return ("code", text)


def image(name: str, caption: str) -> tuple:
    """A figure: the image file ``name`` (beside the document) and its caption."""
    return ("img", name, caption)


#: The table of contents (of the level-2 and level-3 headings), where it stands.
CONTENTS = ("toc",)


def slug(text: str) -> str:
    """The anchor of a heading as GitHub makes it: lower case, punctuation dropped, blanks to
    hyphens (``"Gain error per channel"`` -> ``gain-error-per-channel``).

    Examples
    --------
    >>> slug("10 % rule of thumb (τ + τ' < 0.1/fmax)")
    '10--rule-of-thumb-τ--τ--01fmax'
    """
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def _anchors(blocks) -> list[tuple[int, str, str]]:
    """``(level, text, anchor)`` of the level-2 and level-3 headings, anchors made unique as
    GitHub does (``-1``, ``-2`` ... on repeats)."""
    return [(b[1], b[2], a) for b, a in zip(blocks, _heading_ids(blocks))
            if a is not None and b[1] in (2, 3)]


def _heading_ids(blocks) -> list[str | None]:
    """The anchor of every block that is a heading (None for other blocks)."""
    seen: dict[str, int] = {}
    out = []
    for b in blocks:
        if b[0] != "h":
            out.append(None)
            continue
        a = slug(b[2])
        n = seen.get(a, 0)
        seen[a] = n + 1
        out.append(a if n == 0 else f"{a}-{n}")
    return out


def _plain(text: str) -> str:
    """Heading text without the backticks of inline code (for the contents)."""
    return text.replace("`", "")


def _md_link_text(text: str) -> str:
    """Heading text as the text of a Markdown link (brackets of per-link labels escaped)."""
    return _plain(text).replace("[", "\\[").replace("]", "\\]")


_CODE = re.compile(r"`([^`\n]+)`")


def _inline_html(text: str) -> str:
    """Escaped text with ```x``` rendered as ``<code>x</code>``."""
    out, last = [], 0
    for m in _CODE.finditer(text):
        out.append(html.escape(text[last:m.start()]))
        out.append(f"<code>{html.escape(m.group(1))}</code>")
        last = m.end()
    out.append(html.escape(text[last:]))
    return "".join(out)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks) -> str:
    """GitHub-flavoured Markdown; images are referenced by file name (beside report.md)."""
    out = []
    for b in blocks:
        kind = b[0]
        if kind == "toc":
            toc = _anchors(blocks)
            if toc:
                out.append("**Contents**\n\n" + "\n".join(
                    f"{'  ' * (level - 2)}- [{_md_link_text(text)}](#{a})"
                    for level, text, a in toc))
        elif kind == "h":
            out.append("#" * b[1] + " " + b[2])
        elif kind == "p":
            out.append(b[1])
        elif kind == "table":
            header, rows = b[1], b[2]
            out.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
            out.append("|" + "|".join("---" for _ in header) + "|")
            out += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows]
        elif kind == "code":
            out.append("```text\n" + b[1] + "\n```")
        elif kind == "img":
            out.append(f"![{b[2]}]({b[1]})\n\n*{b[2]}*")
        elif kind == "list":
            out.append("\n".join(f"- {x}" for x in b[1]))
        out.append("")
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; } h2 { border-bottom: 1px solid #bbb; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f0f0f0; } tr:nth-child(even) td { background: #fafafa; }
pre { background: #f6f6f6; border: 1px solid #ddd; padding: 0.6em; overflow-x: auto;
      font-size: 0.85em; }
figure { margin: 1em 0; } img { max-width: 100%; } figcaption { font-style: italic; }
code { background: #f3f3f3; border-radius: 3px; padding: 0 0.25em; font-size: 0.92em; }
nav.contents { border: 1px solid #ddd; background: #fbfbfb; padding: 0.4em 1em;
               margin: 1em 0; } nav.contents ul { margin: 0.2em 0; }
"""


def render_html(blocks, directory: str | Path, title: str = "report") -> str:
    """A single self-contained HTML page: images read from ``directory`` and embedded (base64)."""
    e, i = html.escape, _inline_html
    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
           f"<title>{e(_plain(title))}</title><style>{_CSS}</style></head><body>"]
    ids = _heading_ids(blocks)
    for b, anchor in zip(blocks, ids):
        kind = b[0]
        if kind == "toc":
            toc = _anchors(blocks)
            if toc:
                out.append(_html_contents(toc))
        elif kind == "h":
            out.append(f"<h{b[1]} id=\"{e(anchor)}\">{i(b[2])}</h{b[1]}>")
        elif kind == "p":
            out.append(f"<p>{i(b[1])}</p>")
        elif kind == "table":
            out.append("<table><thead><tr>" + "".join(f"<th>{i(h)}</th>" for h in b[1])
                       + "</tr></thead><tbody>")
            out += ["<tr>" + "".join(f"<td>{i(c)}</td>" for c in r) + "</tr>" for r in b[2]]
            out.append("</tbody></table>")
        elif kind == "code":
            out.append(f"<pre>{e(b[1])}</pre>")
        elif kind == "img":
            data = base64.b64encode((Path(directory) / b[1]).read_bytes()).decode("ascii")
            mime = "image/svg+xml" if b[1].endswith(".svg") else "image/png"
            out.append(f"<figure><img src=\"data:{mime};base64,{data}\" alt=\"{e(b[2])}\">"
                       f"<figcaption>{e(b[2])}</figcaption></figure>")
        elif kind == "list":
            out.append("<ul>" + "".join(f"<li>{i(x)}</li>" for x in b[1]) + "</ul>")
    out.append("</body></html>")
    return "\n".join(out)


def _html_contents(toc) -> str:
    """The contents as nested lists: level-3 headings inside their level-2 item."""
    out, open3 = ["<nav class=\"contents\"><p><strong>Contents</strong></p><ul>"], False
    for n, (level, text, a) in enumerate(toc):
        link = f"<a href=\"#{html.escape(a)}\">{html.escape(_plain(text))}</a>"
        if level == 2:
            if open3:
                out.append("</ul>")
                open3 = False
            if n:
                out.append("</li>")
            out.append(f"<li>{link}")
        else:
            if not open3:
                out.append("<ul>")
                open3 = True
            out.append(f"<li>{link}</li>")
    out.append(("</ul>" if open3 else "") + ("</li>" if toc else "") + "</ul></nav>")
    return "".join(out)
