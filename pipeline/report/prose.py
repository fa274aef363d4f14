"""The report's words: one Markdown template per section in pipeline/report/templates/, filled by the
section's code with the numbers and verdicts it computed (Jinja2). Light on purpose: the report stage's
fingerprint reads TEMPLATES, and `status` must not import plotting."""

from __future__ import annotations

from pathlib import Path

import jinja2

TEMPLATES = Path(__file__).with_name("templates")  # the report's prose, one Markdown template per section
_PROSE = jinja2.Environment(
    loader=jinja2.FileSystemLoader(TEMPLATES),
    undefined=jinja2.StrictUndefined,  # a value the code forgot to give fails the report, not a blank
    trim_blocks=True,
    autoescape=False,  # Markdown, not HTML
)
_PROSE.filters |= {
    "g": lambda v: f"{v:g}",
    "pct": lambda v: f"{v:.0%}",
    # a ratio of times, the other's over this one's: '2.3x faster than' or '1.8x slower than'
    "ratio": lambda r: f"{r:.1f}x faster than" if r >= 1 else f"{1 / r:.1f}x slower than",
    # core-seconds as '1.2 core-hours' from one hour up, else '43 core-minutes'
    "core_time": lambda s: f"{s / 3600:.1f} core-hours" if s >= 3600 else f"{s / 60:.0f} core-minutes",
}


def prose(name: str, **values) -> list[str]:
    """The lines of template `name` (templates/<name>.md) filled with `values`: the words live in the
    template, the numbers and verdicts come from the code."""
    return _PROSE.get_template(f"{name}.md").render(**values).split("\n")
