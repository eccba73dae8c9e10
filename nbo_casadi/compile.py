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

Loading a library runs its code, and the checksum only guards against corruption (whoever
can write the library can write its record). So the cache folder is created private (0700;
libraries 0700, records and locks 0600), and before anything is loaded from it the folder
must be a real directory (not a symlink) owned by this user and not writable by group or
others, and every folder above it (symlinks followed) owned by root or this user and not
writable by group or others unless it has the sticky bit (like ``/tmp``): nobody else can
then put files in it or swap it. A library or record that is a symlink, is owned by someone
else or is writable by group or others is not loaded but removed and rebuilt. A folder that
fails the checks is not used at all: a :class:`UnsafeCacheWarning` names it and the reason,
and the library is built afresh in a private temporary folder of this process (removed at
exit), or the solver stays uncompiled when there is no compiler. Every process runs these
checks, dask and process-pool workers included: a shared ``NBO_CACHE_DIR`` (e.g. on a
cluster's shared home) is used only when it passes them, else each worker builds its own.

Compiling is on by default: the first solve of a structure compiles it (a notice on
stderr says so; ~40-100 s of gcc for two_uav, once per machine), every later process loads
the cached library. ``NBO_COMPILE=0`` (or ``off``/``no``/``false``) switches it off, e.g.
for the test suite, which never waits for a compiler. With no C compiler on PATH the
uncompiled solver is used whatever ``NBO_COMPILE`` says.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import warnings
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


class UnsafeCacheWarning(UserWarning):
    """A cache folder or a file in it failed the safety checks and was not loaded from."""


def _owner_and_mode(st: os.stat_result) -> str:
    """Why a cache folder or file with this ``lstat`` is not this user's alone, or ""."""
    if st.st_uid != os.geteuid():
        return f"is owned by uid {st.st_uid}, not by this user (uid {os.geteuid()})"
    if st.st_mode & 0o022:
        return f"is writable by group or others (mode {stat.S_IMODE(st.st_mode):04o})"
    return ""


def _unsafe_ancestor(path: Path) -> str:
    """Why one of the folders ``path`` goes through (``path`` included, symlinks followed
    component by component) would let another user swap what lies below it, or "". Each
    must be owned by root or this user and not writable by group or others, unless it has
    the sticky bit (then others cannot rename or delete what is not theirs)."""
    current, links = Path("/"), 0
    pending = list((path if path.is_absolute() else Path.cwd() / path).parts[1:])
    while True:
        try:
            st = os.stat(current)
        except OSError as exc:
            return f"cannot inspect {current} ({exc.strerror})"
        if st.st_uid not in (0, os.geteuid()):
            return f"lies in {current}, owned by uid {st.st_uid} (not root or this user)"
        if st.st_mode & 0o022 and not st.st_mode & stat.S_ISVTX:
            return (
                f"lies in {current}, writable by group or others without the sticky bit"
                f" (mode {stat.S_IMODE(st.st_mode):04o})"
            )
        while pending and pending[0] in ("", "."):
            pending.pop(0)
        if not pending:
            return ""
        name = pending.pop(0)
        if name == "..":
            current = current.parent
            continue
        entry = current / name
        try:
            is_link = stat.S_ISLNK(os.lstat(entry).st_mode)
            target = Path(os.readlink(entry)) if is_link else None
        except OSError as exc:
            return f"cannot inspect {entry} ({exc.strerror})"
        if target is None:
            current = entry
            continue
        links += 1
        if links > 40:
            return f"has too many levels of symlinks at {entry}"
        if target.is_absolute():
            current, pending = Path("/"), list(target.parts[1:]) + pending
        else:
            pending = list(target.parts) + pending


def _unsafe_folder(directory: Path) -> str:
    """Why code must not be loaded from the folder ``directory``, or "" when only this user
    (and root) can change what is in it (module docstring)."""
    if not hasattr(os, "geteuid"):
        return "cannot be checked here (no POSIX file owners)"
    try:
        st = os.lstat(directory)
    except OSError as exc:
        return f"cannot be inspected ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symlink (point NBO_CACHE_DIR at the folder itself)"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a directory"
    return _owner_and_mode(st) or _unsafe_ancestor(directory.parent)


def _unsafe_file(path: Path) -> str:
    """Why the cache file ``path`` (which exists) must not be used, or ""."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return ""
    except OSError as exc:
        return f"cannot be inspected ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symlink"
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    return _owner_and_mode(st)


def _private_folder(directory: Path) -> str:
    """Create ``directory`` and its missing parents with mode 0700; return why it is not
    safe to load code from (:func:`_unsafe_folder`), or ""."""
    missing = []
    current = Path.cwd() / directory
    while not os.path.lexists(current) and current != current.parent:
        missing.append(current)
        current = current.parent
    for folder in reversed(missing):
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:  # made by a concurrent process: checked below like any
            pass
        except OSError as exc:
            return f"cannot be created ({exc.strerror})"
    return _unsafe_folder(directory)


_fallback: tuple[int, Path] | None = None  # (pid, folder): the private folder of this process


def _fallback_folder() -> tuple[Path | None, str]:
    """This process's private temporary cache folder (``tempfile.mkdtemp``, mode 0700,
    removed at exit), created on first use; (None, reason) when it cannot be made safe."""
    global _fallback
    if _fallback is None or _fallback[0] != os.getpid() or not _fallback[1].is_dir():
        try:
            folder = Path(tempfile.mkdtemp(prefix="nbo_casadi_cache_"))
        except OSError as exc:
            return None, f"no private temporary folder ({exc.strerror})"
        _fallback = (os.getpid(), folder)
        atexit.register(_remove_fallback, os.getpid(), folder)
    folder = _fallback[1]
    problem = _unsafe_folder(folder)
    return (None, f"the private folder {folder} {problem}") if problem else (folder, "")


def _remove_fallback(pid: int, folder: Path) -> None:
    if os.getpid() == pid:  # not from a forked child: the folder is its parent's
        shutil.rmtree(folder, ignore_errors=True)


def _warn(message: str) -> None:
    warnings.warn(f"nbo_casadi: {message}", UnsafeCacheWarning, stacklevel=2)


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
        os.chmod(built, 0o700)  # whatever the umask: only this user may change them
        os.chmod(tmp_meta, 0o600)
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
    """The cache protocol of every compiled library (module docstring). ``directory`` is
    created private if missing and checked; if it fails the checks or cannot be used, a
    warning says why and this process's private temporary folder is used instead. Returns
    (loaded library or None, hit, rebuilt, library path, reason when None)."""
    problem = _private_folder(directory)
    if not problem:
        try:
            return _in_folder(directory, name, key, load, build)
        except OSError as exc:
            problem = f"cannot be used ({exc})"
    fallback, why = _fallback_folder()
    if fallback is None:
        _warn(f"not using the cache folder {directory}: it {problem}; and {why}")
        return None, False, False, None, f"cache folder {directory} {problem}"
    _warn(
        f"not loading compiled NLPs from {directory}: it {problem}; using the private folder"
        f" {fallback} instead, built afresh (keep caches in a folder of your own, mode 0700)"
    )
    try:
        return _in_folder(fallback, name, key, load, build)
    except OSError as exc:
        return None, False, False, None, f"private cache folder {fallback}: {exc}"


def _in_folder(
    directory: Path, name: str, key: str, load: Callable[[Path], T], build: Callable
) -> tuple[T | None, bool, bool, Path | None, str]:
    """The cache protocol in a checked folder, under the key's lock: a cached library whose
    files pass the checks and whose record matches is loaded (a hit); files that fail the
    checks (with a warning), or are corrupt or unloadable, are removed (rebuilt) and
    ``build(library, meta)`` compiles a new one, or returns the reason not to. Raises
    OSError when the lock or the old files cannot be handled."""
    library, meta = _paths(directory, name, key)
    rebuilt = False
    with _Lock(directory / f"{library.stem}.lock"):
        if os.path.lexists(library) or os.path.lexists(meta):
            unsafe = [(p, why) for p in (library, meta) if (why := _unsafe_file(p))]
            for path, why in unsafe:
                _warn(f"not loading {path}: it {why}; removing it and building afresh")
            if not unsafe and _valid(library, meta, key):
                try:
                    return load(library), True, False, library, ""
                except RuntimeError:
                    pass
            rebuilt = True  # unsafe, corrupt or unloadable: remove and build again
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
        if fcntl is not None:  # mode 0600, and never through a symlink
            flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
            self.fh = os.open(self.path, flags, 0o600)
            try:
                fcntl.flock(self.fh, fcntl.LOCK_EX)
            except BaseException:
                os.close(self.fh)
                raise
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            fcntl.flock(self.fh, fcntl.LOCK_UN)
            os.close(self.fh)
            self.fh = None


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
            f" in {library.parent}; NBO_COMPILE=0 skips it) ...",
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


class SolverVariant:
    """The NLP of ``base`` under other IPOPT ``options``, created on its first call: from
    ``base``'s compiled library when it has one (no second compile), else uncompiled.
    Behaves like the ``casadi.Function`` it wraps."""

    def __init__(self, base, nlp: dict, options: dict):
        self.base, self.nlp, self.options = base, nlp, options
        self._solver: ca.Function | None = None

    @property
    def function(self) -> ca.Function:
        if self._solver is None:
            source, name = self.nlp, self.base.name
            if isinstance(self.base, LazySolver):
                _ = self.base.function  # compiles or loads the library, once
                info = self.base.info
                if info is not None and info.compiled:
                    source = str(info.library)
            else:
                name = self.base.name()
            self._solver = ca.nlpsol(name, "ipopt", source, self.options)
        return self._solver

    def __call__(self, *args, **kwargs):
        return self.function(*args, **kwargs)

    def __getattr__(self, attr):
        if attr.startswith("_"):
            raise AttributeError(attr)
        return getattr(self.function, attr)
