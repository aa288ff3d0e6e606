"""The product speaks of how things are, not of how they came to be: no development history in
code, comments, docs or tests (that is `git log`'s, and CHANGELOG.md's per version)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The words of a work log and its tracker numbers; spelt with classes, so that this file, the
# check itself, does not match the plain grep the project's docs give for the same rule.
HISTORY = re.compile(r"s[e]ssion|[i]ssue [0-9]", re.IGNORECASE)
SKIP = {".venv", "build", "out", ".git", "install", "log"}


def test_no_file_speaks_of_development_history():
    hits = []
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if path.suffix not in (".py", ".md") or rel.parts[0] in SKIP or rel.name == "CHANGELOG.md":
            continue
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)
