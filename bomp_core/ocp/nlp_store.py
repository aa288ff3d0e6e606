"""CasADi functions on disk, one entry per built NLP, so that a fresh process loads what an
earlier one built (`bomp_core.ocp.nlp.NlpCache` decides what goes in).

An entry is one file: the payload (CasADi's serialization of the functions), a JSON header line
(what the entry is for, its payload's length and CRC), and a fixed-width trailer with the
header's offset. The payload comes first so that CasADi's file deserializer reads it in place,
about a fifth faster than from a Python string. It is written to a temporary file in the same
directory and renamed into place, so a reader (another process, e.g. parallel test nodes) sees a
whole entry or none. A file that does not read back whole, for whatever reason, counts as
missing: the caller builds again and overwrites it.

Entry names hash everything a build depends on besides its key: the CasADi and numpy versions
and the source of the packages that build NLPs, so that a code change never loads a stale NLP.
An entry compiled by `bomp nlp compile` has its library beside it (`bomp_core.ocp.nlp_compiled`),
which a load takes instead of the payload.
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
from typing import Any, BinaryIO

import casadi as ca
import numpy as np

from bomp_core.ocp.nlp_compiled import LIBRARY_SUFFIX, compile_functions, library_path, load_library

FORMAT = 2
SUFFIX = ".nlp"
# The trailer: the header's byte offset in the file, as this many ASCII digits and a newline.
TRAILER_DIGITS = 19
CRC_CHUNK_BYTES = 1 << 22
ENV_DIR = "BOMP_NLP_CACHE_DIR"
# The bomp_core packages whose source shapes a built NLP (symbols, transcription, formulations,
# the vehicle models and their footprints, the planner's stages, the bench methods' own builds).
_NLP_PACKAGES = ("geometry", "model", "ocp", "collision", "planner", "bench/methods")
# Entries of other code versions are removed once this old (a checkout shared by branches
# rebuilds at most once a switch), or, oldest first, while the directory holds more than
# MAX_BYTES: one version's whole set is under 1 GB, and a developer's every edit of the NLP
# source is a new version.
STALE_AFTER_S = 7 * 24 * 3600.0
MAX_BYTES = 2 * 2**30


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


def _read_header(f: BinaryIO) -> dict[str, Any]:
    """The header of the open entry f; ValueError when the file has none that reads."""
    f.seek(0, os.SEEK_END)
    size = f.tell()
    if size < TRAILER_DIGITS + 1:
        raise ValueError("no trailer")
    f.seek(size - TRAILER_DIGITS - 1)
    offset = int(f.read(TRAILER_DIGITS))
    if not 0 <= offset < size - TRAILER_DIGITS - 1:
        raise ValueError("the trailer points outside the file")
    f.seek(offset)
    header = json.loads(f.read(size - TRAILER_DIGITS - 1 - offset))
    if not isinstance(header, dict) or header.get("format") != FORMAT or header.get("length") != offset:
        raise ValueError("not an entry of this format")
    return header


def _unpacked(path: Path, f: BinaryIO, header: dict[str, Any]) -> tuple[ca.Function, ...]:
    """The functions of the open entry f at path, when its payload matches its header;
    ValueError otherwise."""
    f.seek(0)
    crc, left = 0, int(header["length"])
    while left > 0:  # in pieces: CasADi reads the payload itself, from the file
        piece = f.read(min(left, CRC_CHUNK_BYTES))
        if not piece:
            break
        crc, left = zlib.crc32(piece, crc), left - len(piece)
    if left or crc != header.get("crc32"):
        raise ValueError("the payload does not match its header")
    # A writer may have replaced the file since (os.replace): its entry is as whole as this one.
    unpacker = ca.FileDeserializer(str(path))
    functions = tuple(unpacker.unpack() for _ in range(int(header["functions"])))
    if not all(isinstance(fn, ca.Function) for fn in functions):
        raise ValueError("the payload holds something else than functions")
    return functions


def has_library(path: Path, header: dict[str, Any]) -> bool:
    """Whether the entry at path (with its header) has its compiled library."""
    return library_path(path, int(header["crc32"])).is_file()


def _entry_of(library: Path) -> Path:
    """The entry a compiled library was built from (its name without the CRC)."""
    return library.with_name(library.stem.rsplit("-", 1)[0] + SUFFIX)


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
    """A directory of entries. code_digest defaults to `source_digest()` of this checkout;
    max_bytes bounds what other code versions may keep there (`MAX_BYTES`)."""

    directory: Path
    code_digest: str = field(default_factory=source_digest)
    max_bytes: int = MAX_BYTES

    @property
    def stamp(self) -> str:
        """What every entry of this code and these libraries shares (the prefix of its name)."""
        text = f"{FORMAT}|{ca.__version__}|{np.__version__}|{self.code_digest}"
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def path_for(self, key_text: str) -> Path:
        digest = hashlib.sha256(key_text.encode()).hexdigest()[:32]
        return Path(self.directory) / f"{self.stamp}-{digest}{SUFFIX}"

    def load(self, key_text: str) -> StoredEntry | None:
        """The entry for key_text, or None when there is none or it does not read back whole. Its
        compiled library (`bomp_core.ocp.nlp_compiled`), when there is one, instead of its payload."""
        path = self.path_for(key_text)
        try:
            with open(path, "rb") as f:
                header = _read_header(f)
                if header.get("key") != key_text:
                    return None
                compiled = load_library(library_path(path, int(header["crc32"])), header.get("names") or [])
                if compiled is not None and len(compiled) == int(header["functions"]):
                    return StoredEntry(header, compiled)
                return StoredEntry(header, _unpacked(path, f, header))
        except (OSError, ValueError, KeyError, TypeError, RuntimeError):
            return None

    def compiled(self, key_text: str) -> bool:
        """Whether the entry for key_text has its compiled library (loads in milliseconds)."""
        path = self.path_for(key_text)
        try:
            with open(path, "rb") as f:
                header = _read_header(f)
            return has_library(path, header)
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def compile(self, path: Path) -> Path:
        """Compile one entry of this store to its library (`bomp_core.ocp.nlp_compiled`); raises
        CompileError, or ValueError for an entry that does not read back whole."""
        with open(path, "rb") as f:
            header = _read_header(f)
            functions = _unpacked(path, f, header)
        return compile_functions(functions, library_path(path, int(header["crc32"])))

    def entries(self) -> list[tuple[Path, dict[str, Any]]]:
        """This code version's entries that read, with their headers, smallest first."""
        found = []
        for path in Path(self.directory).glob(f"{self.stamp}-*{SUFFIX}"):
            try:
                with open(path, "rb") as f:
                    found.append((path.stat().st_size, path, _read_header(f)))
            except (OSError, ValueError, KeyError, TypeError):
                continue
        return [(path, header) for _, path, header in sorted(found, key=lambda e: (e[0], e[1]))]

    def uncompiled(self) -> list[Path]:
        """This code version's entries without a library yet, largest first."""
        return [path for path, header in reversed(self.entries()) if not has_library(path, header)]

    def save(self, key_text: str, header: dict[str, Any], functions: tuple[ca.Function, ...]) -> bool:
        """Write the entry atomically; False (and nothing written) when the directory refuses it."""
        packer = ca.StringSerializer()
        for fn in functions:
            packer.pack(fn)
        payload = packer.encode().encode("ascii")  # the bytes a FileSerializer writes
        head = dict(header, format=FORMAT, key=key_text, functions=len(functions), length=len(payload),
                    crc32=zlib.crc32(payload), names=[fn.name() for fn in functions])
        target = self.path_for(key_text)
        tmp = None
        try:
            line = json.dumps(head).encode() + b"\n"
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
            with os.fdopen(fd, "wb") as f:
                f.write(payload)
                f.write(line)
                f.write(b"%0*d\n" % (TRAILER_DIGITS, len(payload)))
            os.replace(tmp, target)
            for library in target.parent.glob(f"{target.stem}-*{LIBRARY_SUFFIX}"):
                library.unlink(missing_ok=True)  # a library of the entry this one replaces
        except (OSError, TypeError, ValueError):
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
            return False
        self._prune()
        return True

    def _prune(self) -> None:
        """Remove abandoned temporary files, and other code versions' entries once old enough or
        while the directory holds more than `max_bytes` (oldest first). This version's entries stay."""
        now = time.time()
        others: list[tuple[float, int, Path]] = []
        total = 0
        kept = (SUFFIX, LIBRARY_SUFFIX)
        for path in Path(self.directory).iterdir():
            if path.suffix not in (*kept, ".tmp"):
                continue
            try:
                stat = path.stat()
            except OSError:
                continue  # another process pruned or replaced it first
            ours = path.name.startswith(self.stamp + "-") and path.suffix in kept
            orphan = path.suffix == LIBRARY_SUFFIX and not _entry_of(path).exists()
            if orphan or (not ours and now - stat.st_mtime > (STALE_AFTER_S if path.suffix in kept else 3600.0)):
                path.unlink(missing_ok=True)
                continue
            total += stat.st_size
            if not ours and path.suffix in kept:
                others.append((stat.st_mtime, stat.st_size, path))
        for _, size, path in sorted(others):
            if total <= self.max_bytes:
                break
            path.unlink(missing_ok=True)
            total -= size
