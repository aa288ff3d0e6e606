"""CasADi functions on disk, one entry per built NLP, so that a fresh process loads what an
earlier one built (`bomp_core.ocp.nlp.NlpCache` decides what goes in).

An entry is one file: a JSON header line (what the entry is for, its payload's length and CRC)
and the payload, CasADi's serialization of the functions. It is written to a temporary file in
the same directory and renamed into place, so a reader (another process, e.g. parallel test
nodes) sees a whole entry or none. A file that does not read back whole, for whatever reason,
counts as missing: the caller builds again and overwrites it.

Entry names hash everything a build depends on besides its key: the CasADi and numpy versions
and the source of the packages that build NLPs, so that a code change never loads a stale NLP.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

FORMAT = 1
SUFFIX = ".nlp"
ENV_DIR = "BOMP_NLP_CACHE_DIR"
# The bomp_core packages whose source shapes a built NLP (symbols, transcription, formulations,
# the vehicle models and their footprints, the planner's stages, the bench methods' own builds).
_NLP_PACKAGES = ("geometry", "model", "ocp", "collision", "planner", "bench/methods")
# Entries of other code versions are removed once this old (a checkout shared by branches
# rebuilds at most once a switch, and the directory does not grow without end).
STALE_AFTER_S = 7 * 24 * 3600.0


def source_digest(root: Path | None = None) -> str:
    """Hash of every .py file under the NLP-building packages of bomp_core (root: its directory)."""
    root = root or Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for package in _NLP_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(b"\0")
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def cache_path(env_var: str, name: str) -> Path:
    """$env_var if set, else $XDG_CACHE_HOME/bomp/name (~/.cache/bomp/name): where bomp keeps what
    it saves between processes."""
    if os.environ.get(env_var):
        return Path(os.environ[env_var])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bomp" / name


def default_directory() -> Path:
    """$BOMP_NLP_CACHE_DIR if set, else $XDG_CACHE_HOME/bomp/nlp (~/.cache/bomp/nlp)."""
    return cache_path(ENV_DIR, "nlp")


@dataclass(frozen=True)
class StoredEntry:
    header: dict[str, Any]
    functions: tuple[ca.Function, ...]


@dataclass(frozen=True)
class NlpStore:
    """A directory of entries. code_digest defaults to `source_digest()` of this checkout."""

    directory: Path
    code_digest: str = field(default_factory=source_digest)

    @property
    def stamp(self) -> str:
        """What every entry of this code and these libraries shares (the prefix of its name)."""
        text = f"{FORMAT}|{ca.__version__}|{np.__version__}|{self.code_digest}"
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def path_for(self, key_text: str) -> Path:
        digest = hashlib.sha256(key_text.encode()).hexdigest()[:32]
        return Path(self.directory) / f"{self.stamp}-{digest}{SUFFIX}"

    def load(self, key_text: str) -> StoredEntry | None:
        """The entry for key_text, or None when there is none or it does not read back whole."""
        try:
            with open(self.path_for(key_text), "rb") as f:
                header = json.loads(f.readline())
                payload = f.read()
            if (not isinstance(header, dict) or header.get("format") != FORMAT or header.get("key") != key_text
                    or len(payload) != header.get("length") or zlib.crc32(payload) != header.get("crc32")):
                return None
            unpacker = ca.StringDeserializer(payload.decode("ascii"))
            functions = tuple(unpacker.unpack() for _ in range(int(header["functions"])))
        except (OSError, ValueError, KeyError, TypeError, RuntimeError):
            return None
        if not all(isinstance(fn, ca.Function) for fn in functions):
            return None
        return StoredEntry(header, functions)

    def save(self, key_text: str, header: dict[str, Any], functions: tuple[ca.Function, ...]) -> bool:
        """Write the entry atomically; False (and nothing written) when the directory refuses it."""
        packer = ca.StringSerializer()
        for fn in functions:
            packer.pack(fn)
        payload = packer.encode().encode("ascii")
        head = dict(header, format=FORMAT, key=key_text, functions=len(functions), length=len(payload),
                    crc32=zlib.crc32(payload))
        target = self.path_for(key_text)
        tmp = None
        try:
            line = json.dumps(head).encode() + b"\n"
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
            with os.fdopen(fd, "wb") as f:
                f.write(line)
                f.write(payload)
            os.replace(tmp, target)
        except (OSError, TypeError, ValueError):
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            return False
        self._prune()
        return True

    def _prune(self) -> None:
        """Remove other code versions' entries and abandoned temporary files, once old enough."""
        now = time.time()
        for path in Path(self.directory).iterdir():
            ours = path.name.startswith(self.stamp + "-") and path.suffix == SUFFIX
            if ours or not (path.suffix in (SUFFIX, ".tmp")):
                continue
            try:
                if now - path.stat().st_mtime > (STALE_AFTER_S if path.suffix == SUFFIX else 3600.0):
                    path.unlink()
            except OSError:
                pass  # another process pruned or replaced it first; nothing left to do
