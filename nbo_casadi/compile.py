"""Compiled NLPs: C code of an NLP's functions, compiled once per problem structure and
cached on disk, so that the next process starts with the compiled solver at once.

What is compiled: the functions IPOPT calls (objective, constraints, their gradients and
Jacobians, the exact Hessian of the Lagrangian), written by CasADi's code generator
(``nlpsol.generate_dependencies``) and built into a shared library with the system C
compiler; the solver is then ``nlpsol(name, "ipopt", "<library>.so", options)``.

Why (measured on this 2-core machine, ``tools/bench.py``): in the NBO NLP nearly all the
time of an uncompiled solve is the exact Hessian of the covariance recursion, evaluated by
CasADi's SX virtual machine (two_uav, agent frame: 236 k instructions, ~2 ms per call, 70 %
of a ~30 ms solve). Compiled with ``gcc -O1`` it takes ~0.13 ms and a solve ~10 ms CPU; the
rest is IPOPT itself. Compiling costs ~50 s of CPU (~100 s wall on the shared machine) per
structure, once; loading a cached library ~20 ms. The fast search also scores candidates
with the library's ``nlp_f`` (2.6x faster than the SX virtual machine).

The cache key is a SHA-256 of the CasADi version, the serialized NLP (every model constant
and the problem's shape are in it), the solver options and the compiler flags. Next to each
library a small JSON file records the library's own SHA-256: a library whose hash does not
match (truncated, overwritten, half written) or that fails to load is detected, deleted and
rebuilt. Builds are serialised per key with a file lock, and files appear atomically
(``os.replace``), so concurrent processes never load a partial library.

Compiling is on by default: the first solve of a structure compiles it (a notice on
stderr says so; ~40-100 s of gcc for two_uav, once per machine), every later process loads
the cached library. ``NBO_COMPILE=0`` (or ``off``/``no``/``false``) switches it off, e.g.
for the test suite, which never waits for a compiler. With no C compiler on PATH the
uncompiled solver is used whatever ``NBO_COMPILE`` says.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import casadi as ca

try:  # file locks: POSIX only; elsewhere concurrent builds just both build
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

COMPILE_ENV = "NBO_COMPILE"
CACHE_ENV = "NBO_CACHE_DIR"
DEFAULT_FLAGS = ("-O1",)
# Above this many Hessian instructions gcc would take many minutes (and the C file hundreds
# of MB): such structures (e.g. 4 UAVs x 4 targets and up) stay uncompiled.
MAX_COMPILE_INSTRUCTIONS = 500_000
FORMAT = 1  # bump when the cache layout changes
T = TypeVar("T")


def compile_enabled() -> bool:
    """True unless ``NBO_COMPILE`` switches compiled solvers off (``0``, ``off``, ``no``,
    ``false``)."""
    return os.environ.get(COMPILE_ENV, "1").strip().lower() not in ("0", "off", "no", "false")


def cache_dir() -> Path:
    """``$NBO_CACHE_DIR``, else ``$XDG_CACHE_HOME/nbo_casadi``, else ``~/.cache/nbo_casadi``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "nbo_casadi"


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set and found, else gcc, else cc; None when there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    return None


@dataclass
class CompileInfo:
    """How a solver was obtained (for benchmarks and tests)."""

    compiled: bool  # True: the solver runs the compiled library
    cache_hit: bool  # True: the library came from the cache (no compiler run)
    rebuilt: bool  # True: a cached library was found corrupt and rebuilt
    key: str
    library: Path | None
    seconds: float  # wall time of obtaining the solver (codegen + compile, or load)
    reason: str = ""  # why not compiled, if not


def structure_key(nlp: dict, options: dict, flags: tuple[str, ...] | None = None) -> str:
    """SHA-256 of what the compiled library depends on."""
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    fn = ca.Function("nbo_nlp_key", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    h = hashlib.sha256()
    h.update(f"nbo_casadi-compile-{FORMAT}|casadi-{ca.__version__}|".encode())
    h.update(fn.serialize().encode())
    h.update(json.dumps(options, sort_keys=True, default=str).encode())
    h.update(" ".join(flags).encode())
    return h.hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _paths(directory: Path, name: str, key: str) -> tuple[Path, Path]:
    stem = f"{name}_{key[:24]}"
    return directory / f"{stem}.so", directory / f"{stem}.json"


def _valid(library: Path, meta: Path, key: str) -> bool:
    try:
        info = json.loads(meta.read_text())
        return info.get("key") == key and info.get("sha256") == _sha256(library)
    except (OSError, ValueError):
        return False


def _compile(
    function: ca.Function, name: str, library: Path, meta: Path, key: str, cc: str, flags
) -> None:
    """Generate C for ``function`` (an nlpsol: the functions it calls) and build ``library``
    (atomically)."""
    directory = library.parent
    begin = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=".build_", dir=directory) as tmp:
        source = f"{name}.c"
        cwd = os.getcwd()
        os.chdir(tmp)  # the code generators write into the working directory
        try:
            if function.is_a("Nlpsol", True):
                function.generate_dependencies(source)
            else:
                function.generate(source)
        finally:
            os.chdir(cwd)
        built = Path(tmp) / library.name
        subprocess.run(
            [cc, "-fPIC", "-shared", *flags, str(Path(tmp) / source), "-o", str(built)],
            check=True,
            capture_output=True,
        )
        record = {
            "key": key,
            "sha256": _sha256(built),
            "casadi": ca.__version__,
            "flags": list(flags),
            "compiler": cc,
            "build_seconds": round(time.perf_counter() - begin, 3),  # codegen + compile, wall
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        tmp_meta = Path(tmp) / meta.name
        tmp_meta.write_text(json.dumps(record, indent=1))
        os.replace(built, library)
        os.replace(tmp_meta, meta)


def _hessian_instructions(solver: ca.Function) -> int:
    try:
        return int(solver.get_function("nlp_hess_l").n_instructions())
    except RuntimeError:  # no exact Hessian (e.g. limited-memory): judge by the gradient
        return int(solver.get_function("nlp_grad_f").n_instructions())


def _through_cache(
    directory: Path, name: str, key: str, load: Callable[[Path], T], build: Callable
) -> tuple[T | None, bool, bool, Path | None, str]:
    """The cache protocol of every compiled library (module docstring), under the key's
    lock: a valid cached library is loaded (a hit); a corrupt or unloadable one is removed
    (rebuilt) and ``build(library, meta)`` compiles a new one, or returns the reason not to.
    Returns (loaded library or None, hit, rebuilt, library path, reason when None)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return None, False, False, None, f"cache folder {directory} not writable: {exc.strerror}"
    library, meta = _paths(directory, name, key)
    rebuilt = False
    with _Lock(directory / f"{library.stem}.lock"):
        if library.exists() or meta.exists():
            if _valid(library, meta, key):
                try:
                    return load(library), True, False, library, ""
                except RuntimeError:
                    pass
            rebuilt = True  # corrupt or unloadable: remove and build again
            for path in (library, meta):
                path.unlink(missing_ok=True)
        try:
            reason = build(library, meta)
            if reason:
                return None, False, rebuilt, None, reason
            return load(library), False, rebuilt, library, ""
        except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
            for path in (library, meta):
                path.unlink(missing_ok=True)
            return None, False, rebuilt, None, f"compilation failed: {exc}"


def compiled_function(
    function: ca.Function, directory: Path | None = None, flags: tuple[str, ...] | None = None
) -> tuple[ca.Function, CompileInfo]:
    """``function`` (an SX Function without derivatives, e.g. the nested objective the fast
    search scores candidates with) as compiled C, cached like the solvers; the function
    itself when there is no compiler or the build fails."""
    start = time.perf_counter()
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    h = hashlib.sha256()
    h.update(f"nbo_casadi-function-{FORMAT}|casadi-{ca.__version__}|".encode())
    h.update(function.serialize().encode())
    h.update(" ".join(flags).encode())
    key, name = h.hexdigest(), function.name()
    cc = find_compiler()

    def build(library: Path, meta: Path) -> str:
        if cc is None:
            return "no C compiler found (set CC or install gcc)"
        _compile(function, name, library, meta, key, cc, flags)
        return ""

    directory = Path(directory) if directory is not None else cache_dir()
    compiled, hit, rebuilt, library, reason = _through_cache(
        directory, name, key, lambda path: ca.external(name, str(path)), build
    )
    seconds = time.perf_counter() - start
    if compiled is None:
        return function, CompileInfo(False, False, rebuilt, key, None, seconds, reason)
    return compiled, CompileInfo(True, hit, rebuilt, key, library, seconds)


class _Lock:
    def __init__(self, path: Path):
        self.path, self.fh = path, None

    def __enter__(self):
        if fcntl is not None:
            self.fh = open(self.path, "a")
            fcntl.flock(self.fh, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            fcntl.flock(self.fh, fcntl.LOCK_UN)
            self.fh.close()


def compiled_nlpsol(
    name: str,
    nlp: dict,
    options: dict,
    directory: Path | None = None,
    flags: tuple[str, ...] | None = None,
    compiler: str | None = None,
    max_instructions: int | None = None,
) -> tuple[ca.Function, CompileInfo]:
    """An IPOPT solver for ``nlp`` running compiled C: from the cache when a valid library
    is there, else generated, compiled and cached. Falls back to the uncompiled solver (with
    ``CompileInfo.compiled`` False and the reason) when there is no C compiler or the build
    fails, or when the NLP is too large to compile in reasonable time
    (``max_instructions``, default :data:`MAX_COMPILE_INSTRUCTIONS`)."""
    start = time.perf_counter()
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    if max_instructions is None:
        max_instructions = MAX_COMPILE_INSTRUCTIONS
    key = structure_key(nlp, options, flags)
    directory = Path(directory) if directory is not None else cache_dir()
    cc = compiler or find_compiler()
    uncompiled: ca.Function | None = None  # built once, for the size check and the fallback

    def build(library: Path, meta: Path) -> str:
        nonlocal uncompiled
        if cc is None:
            return "no C compiler found (set CC or install gcc)"
        uncompiled = ca.nlpsol(name, "ipopt", nlp, options)
        size = _hessian_instructions(uncompiled)
        if size > max_instructions:
            return f"too large to compile ({size} Hessian instructions > {max_instructions})"
        print(
            f"nbo_casadi: compiling an NLP to C once ({size} Hessian instructions; cached"
            f" in {directory}; NBO_COMPILE=0 skips it) ...",
            file=sys.stderr,
            flush=True,
        )
        _compile(uncompiled, name, library, meta, key, cc, flags)
        return ""

    solver, hit, rebuilt, library, reason = _through_cache(
        directory, name, key, lambda path: ca.nlpsol(name, "ipopt", str(path), options), build
    )
    if solver is None:
        solver = uncompiled if uncompiled is not None else ca.nlpsol(name, "ipopt", nlp, options)
        return solver, CompileInfo(
            False, False, rebuilt, key, None, time.perf_counter() - start, reason
        )
    return solver, CompileInfo(True, hit, rebuilt, key, library, time.perf_counter() - start)


class LazySolver:
    """A solver that is created on its first call: compiled when :func:`compile_enabled`,
    else plain. Problems that are built but never solved (e.g. the world-frame problem of a
    fast search, which solves in the agent frame) then never pay for a compilation.
    Behaves like the ``casadi.Function`` it wraps (calls and attributes are forwarded)."""

    def __init__(self, name: str, nlp: dict, options: dict, compiled: bool | None = None):
        self.name, self.nlp, self.options = name, nlp, options
        self.compiled = compile_enabled() if compiled is None else compiled
        self._solver: ca.Function | None = None
        self.info: CompileInfo | None = None

    @property
    def function(self) -> ca.Function:
        if self._solver is None:
            if self.compiled:
                self._solver, self.info = compiled_nlpsol(self.name, self.nlp, self.options)
            else:
                self._solver = ca.nlpsol(self.name, "ipopt", self.nlp, self.options)
        return self._solver

    def __call__(self, *args, **kwargs):
        return self.function(*args, **kwargs)

    def __getattr__(self, attr):
        if attr.startswith("_"):
            raise AttributeError(attr)
        return getattr(self.function, attr)
