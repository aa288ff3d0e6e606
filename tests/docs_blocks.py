"""The fenced code blocks of the README and the docs, as the tests that run them read them."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = tuple(sorted((ROOT / "docs").glob("*.md")))
_FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def fenced(path: Path, language: str) -> list[str]:
    """The bodies of the blocks fenced as ```language in the file, in order."""
    return [body for lang, body in _FENCE.findall(path.read_text()) if lang == language]


def shell_commands(path: Path) -> list[str]:
    """The commands of the file's ```sh blocks, one per logical line (backslash continuations
    joined), comments kept for shlex to drop."""
    commands = []
    for block in fenced(path, "sh"):
        commands += [line.strip() for line in block.replace("\\\n", " ").splitlines() if line.strip()]
    return commands
