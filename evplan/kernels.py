"""Compiled model kernels: CasADi Functions as C, compiled once, cached on disk.

A *kernel* is a fixed CasADi Function of the catalogue (a simulation step looped over a
chunk of intervals, the OCP stage and its derivatives) that takes the parameter vector
``p`` as an input, so one compiled library serves every vehicle of a structure and every
cycle. :func:`compiled` generates C with CasADi's ``CodeGenerator``, compiles it with the
system compiler (``$CC``, else ``cc``/``gcc``/``clang``) at ``-O2``, stores the library
under a name derived from the SHA-256 of the source, the compiler, its flags and the
CasADi version (written to a temporary file, then renamed into place: concurrent
processes never see a half-written library), and loads it with ``casadi.external``.

Without a compiler, when compilation fails, or with ``EVPLAN_KERNELS=interpreted``, the
same Functions run in CasADi's interpreter with identical results; :func:`kernel_path`
says which path runs, and results report it. The cache folder is
``$EVPLAN_CACHE_DIR`` or ``~/.cache/evplan``.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from evplan.errors import EvplanWarning

#: Compiler flags (part of the cache key).
CFLAGS = ("-O2", "-fPIC", "-shared")
#: Environment switch: ``interpreted`` runs every kernel in CasADi's interpreter.
ENV_SWITCH = "EVPLAN_KERNELS"

_LOADED: dict[str, list[ca.Function]] = {}
_FAILED: set[str] = set()
#: the loaded kernels by the SHA-256 of their Functions' serialised form
_SEEN: dict[str, list[ca.Function]] = {}


def _compiler() -> str | None:
    return _find_compiler(os.environ.get("CC", ""))


@functools.cache
def _find_compiler(cc: str) -> str | None:
    if cc:
        return shutil.which(cc)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def kernel_path() -> str:
    """``"compiled"`` when kernels are compiled here, else ``"interpreted"``."""
    if os.environ.get(ENV_SWITCH, "").strip().lower() == "interpreted" or _compiler() is None:
        return "interpreted"
    return "compiled"


def cache_dir() -> Path:
    """Where compiled kernels are kept (``$EVPLAN_CACHE_DIR`` or ``~/.cache/evplan``)."""
    root = os.environ.get("EVPLAN_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "evplan"
    return base / f"casadi-{ca.__version__}"


def compiled(
    name: str, functions: list[ca.Function], *, differentiable: tuple[int, ...] = ()
) -> tuple[list[ca.Function], str]:
    """``functions`` compiled into one library (cached), or themselves; and which path.

    Parameters
    ----------
    name : str
        Library name (a prefix of the cached file).
    functions : list of casadi.Function
        Numeric Functions to generate C for, in one library.
    differentiable : tuple of int
        Indices of the Functions whose first derivatives (``fwd1_``, ``adj1_``, ``jac_``)
        go into the library too, so that CasADi can differentiate the loaded Function
        (``nlpsol`` does so once when it is built).

    Returns
    -------
    (list of casadi.Function, str)
        The loaded external Functions (same names, inputs and outputs) and
        ``"compiled"``; or the given Functions and ``"interpreted"``.
    """
    cc = _compiler()
    if kernel_path() == "interpreted" or cc is None:
        return functions, "interpreted"
    # the same Functions again (a re-plan builds its NLP anew): known by their serialised
    # form, which takes a fraction of a millisecond against ~20 ms to generate the C
    quick = hashlib.sha256(
        "\n".join([name, repr(differentiable), *(f.serialize() for f in functions)]).encode()
    ).hexdigest()
    if quick in _SEEN:
        return _SEEN[quick], "compiled"
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for i, f in enumerate(functions):
        cg.add(f)
        if i in differentiable:
            for d in (f.forward(1), f.reverse(1), f.jacobian()):
                cg.add(d)
    source = cg.dump()
    key = hashlib.sha256(
        "\n".join([source, cc, " ".join(CFLAGS), ca.__version__]).encode()
    ).hexdigest()[:20]
    if key in _LOADED:
        _SEEN[quick] = _LOADED[key]
        return _LOADED[key], "compiled"
    if key in _FAILED:
        return functions, "interpreted"
    lib = cache_dir() / f"{name}-{key}.so"
    try:
        if not lib.is_file():
            _build(source, cc, lib)
        loaded = [ca.external(f.name(), str(lib)) for f in functions]
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        _FAILED.add(key)
        warnings.warn(
            f"compiling the model kernel {name!r} failed ({' '.join(str(exc).split())[:200]}); "
            "running it interpreted (same results, slower)",
            EvplanWarning,
            stacklevel=2,
        )
        return functions, "interpreted"
    _LOADED[key] = _SEEN[quick] = loaded
    return loaded, "compiled"


def _build(source: str, cc: str, lib: Path) -> None:
    """Compile ``source`` into ``lib`` atomically (temporary files, then a rename)."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent, prefix=".build-") as tmp:
        src = Path(tmp) / "kernel.c"
        src.write_text(source, encoding="utf-8")
        out = Path(tmp) / lib.name
        proc = subprocess.run(
            [cc, *CFLAGS, str(src), "-o", str(out), "-lm"],
            capture_output=True,
            text=True,
            timeout=600,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"{Path(cc).name} exited {proc.returncode}: {proc.stderr[-400:]}")
        os.replace(out, lib)
