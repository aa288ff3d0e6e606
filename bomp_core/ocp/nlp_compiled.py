"""Stored NLPs compiled to machine code (`bomp nlp compile`), so that a fresh process makes one
ready in milliseconds instead of unpacking CasADi's serialization (a third to half a second for a
stage-2 NLP among moving obstacles; docs/decisions.md, "Compiled NLPs").

CasADi generates C for an entry's functions, and for the first one's reverse derivative too
(nlpsol asks for it once a solve, for the multipliers); the system C compiler builds a shared
library beside the entry, named after the entry and its payload's CRC, so that an entry written
again never loads the library of its predecessor. It compiles at -O0: gcc's optimisers take
minutes on files of this size, and the unoptimised code already runs as fast as CasADi's own
evaluation of the same functions. The library is written to a temporary file and renamed into
place, as entries are; one that does not load counts as missing, and the entry is unpacked.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

LIBRARY_SUFFIX = ".so"
ENV_COMPILER = "CC"
DEFAULT_COMPILER = "gcc"
FLAGS = ("-O0", "-shared", "-fPIC")


class CompileError(RuntimeError):
    """The compiler is missing or refused the generated code."""


def library_path(entry: Path, crc32: int) -> Path:
    """Where the compiled library of an entry with this payload CRC lives."""
    return entry.with_name(f"{entry.stem}-{crc32:08x}{LIBRARY_SUFFIX}")


def compiler_command() -> list[str]:
    """$CC if set (it may carry flags), else gcc."""
    return shlex.split(os.environ.get(ENV_COMPILER) or DEFAULT_COMPILER)


def compile_functions(functions: tuple[ca.Function, ...], target: Path) -> Path:
    """Generate C for the functions (and the first one's reverse derivative) and compile it to
    target, atomically. Raises CompileError."""
    with tempfile.TemporaryDirectory(prefix="bomp_nlp_c_") as folder:
        source = Path(folder) / "nlp.c"
        generator = ca.CodeGenerator(str(source.name), {"with_header": False})
        for fn in functions:
            generator.add(fn)
        generator.add(functions[0].reverse(1))
        generator.generate(str(Path(folder)) + os.sep)
        fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
        os.close(fd)
        command = [*compiler_command(), *FLAGS, str(source), "-o", tmp]
        try:
            done = subprocess.run(command, capture_output=True, text=True, check=False)
        except OSError as exc:
            Path(tmp).unlink(missing_ok=True)
            raise CompileError(f"cannot run {command[0]!r} (set ${ENV_COMPILER}): {exc}") from None
        if done.returncode != 0:
            Path(tmp).unlink(missing_ok=True)
            raise CompileError(f"{command[0]} failed ({done.returncode}): {done.stderr.strip()[-500:]}")
        os.chmod(tmp, 0o600)
        os.replace(tmp, target)
    return target


def load_library(path: Path, names: list[str]) -> tuple[ca.Function, ...] | None:
    """The named functions of a compiled library, each wrapped as an MX function (nlpsol derives
    its own helpers from the NLP function, which a bare external one does not allow); None when
    there is no library or it does not load."""
    if not path.is_file():
        return None
    try:
        return tuple(_wrapped(ca.external(name, str(path))) for name in names)
    except RuntimeError:
        return None


def _wrapped(fn: ca.Function) -> ca.Function:
    inputs = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function(fn.name(), inputs, fn.call(inputs), fn.name_in(), fn.name_out())
