"""The report's table of contents: every section heading, linked by the anchor GitHub gives it."""

from __future__ import annotations

import re

HEADING = re.compile(r"^(#{2,3}) (.+)$")


def slug(heading: str, seen: dict[str, int]) -> str:
    """GitHub's anchor of a heading: lower case, every character but letters, digits, spaces, hyphens and
    underscores dropped, spaces as hyphens; a repeat gets -1, -2, ... (`seen` counts them)."""
    base = "".join(ch for ch in heading.lower() if ch.isalnum() or ch in " -_").replace(" ", "-")
    n = seen.get(base, 0)
    seen[base] = n + 1
    return base if n == 0 else f"{base}-{n}"


def anchor(heading: str) -> str:
    """The anchor of a heading that occurs once in the report."""
    return slug(heading, {})


def with_contents(text: str, after: str = "## Findings") -> str:
    """`text` with a Contents list (its ## and ### headings, linked) inserted before the first ## heading
    that follows the line `after` (or before the first ## heading when there is none)."""
    lines, seen, entries = text.split("\n"), {}, []
    for line in lines:
        m = HEADING.match(line)
        if m:
            depth = len(m.group(1)) - 2
            entries.append(f"{'  ' * depth}- [{m.group(2)}](#{slug(m.group(2), seen)})")
    heads = [i for i, line in enumerate(lines) if line.startswith("## ")]
    start = next((i for i, line in enumerate(lines) if line == after), None)
    at = next((i for i in heads if start is None or i > start), len(lines))
    return "\n".join([*lines[:at], "## Contents", "", *entries, "", *lines[at:]])
