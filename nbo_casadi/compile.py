"""Compiled NLPs: C code of an NLP's functions, compiled once per problem structure and
cached on disk, so that the next process starts with the compiled solver at once.

What is compiled: the functions IPOPT calls (objective, constraints, their gradients and
Jacobians, the exact Hessian of the Lagrangian), written by CasADi's code generator
(``nlpsol.generate_dependencies``) and built into a shared library with the system C
compiler; the solver is then ``nlpsol(name, "ipopt", "<library>.so", options)``. An NLP
whose gradient and Hessian are given as options (the shared-plan frame's split
derivatives, :func:`nbo_casadi.target_block.split_derivatives`) is written function by function into
two C files, its own functions and the given ones, compiled side by side and linked.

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

Compiling is on by default, in the background: the first solve of a structure writes the C
code (about a second), hands the key's lock to a detached process that runs gcc (a notice on
stderr says so) and goes on with the uncompiled solver; every POLL_SECONDS the solver looks
for the library and switches to it between two solves once it is there. The compiler outlives
a short run, and every later process loads the cached library; a process that finds the lock
held solves uncompiled and switches in the same way. ``NBO_COMPILE=wait`` makes the first
solve wait for gcc instead (benchmarks that time compiled solves), ``NBO_COMPILE=0`` (or
``off``/``no``/``false``) switches compiling off, e.g. for the test suite, which never waits
for a compiler. With no C compiler on PATH the uncompiled solver is used whatever
``NBO_COMPILE`` says; in a private fallback folder (removed at exit) nothing is compiled
in the background.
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
from dataclasses import dataclass, replace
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
BUILDING = "compiling in the background"  # CompileInfo.reason while the library is built
BUILDING_ELSEWHERE = "being compiled by another process"
POLL_SECONDS = 1.0  # how often a solver waiting for its library looks for it
T = TypeVar("T")


def compile_mode() -> str:
    """``NBO_COMPILE``: "off" (``0``, ``off``, ``no``, ``false``), "wait" (``wait``: the first
    solve of a structure waits for gcc), else "background" (the default: gcc runs in a
    detached process while the solves go on uncompiled, and they switch to the library once
    it is built; later processes load it from the cache)."""
    value = os.environ.get(COMPILE_ENV, "1").strip().lower()
    if value in ("0", "off", "no", "false"):
        return "off"
    return "wait" if value == "wait" else "background"


def compile_enabled() -> bool:
    """True unless ``NBO_COMPILE`` switches compiled solvers off."""
    return compile_mode() != "off"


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
    # True: the library is being compiled in the background (``library`` is where it will
    # be); :func:`poll_background` loads it once it is there
    pending: bool = False


# IPOPT options that change which functions the library holds (the rest, tolerances and
# the like, are applied when the library is loaded, so one library serves them all)
CODE_SHAPING_OPTIONS = ("ipopt.hessian_approximation",)


def code_options(options: dict) -> dict:
    """The options the generated code depends on: all but IPOPT's run-time settings."""
    return {
        k: v for k, v in options.items() if not k.startswith("ipopt.") or k in CODE_SHAPING_OPTIONS
    }


def library_options(options: dict) -> dict:
    """The options to load a compiled library with: all but the derivative functions given
    as options (``grad_f``, ``hess_lag``), which the library holds compiled under IPOPT's
    names."""
    return {k: v for k, v in options.items() if not isinstance(v, ca.Function)}


def structure_key(nlp: dict, options: dict, flags: tuple[str, ...] | None = None) -> str:
    """SHA-256 of what the compiled library depends on: the NLP's expressions, the options
    that shape the generated code (:func:`code_options`), the compiler flags."""
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    fn = ca.Function("nbo_nlp_key", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    h = hashlib.sha256()
    h.update(f"nbo_casadi-compile-{FORMAT}|casadi-{ca.__version__}|".encode())
    h.update(fn.serialize().encode())
    h.update(json.dumps(code_options(options), sort_keys=True, default=str).encode())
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


def _generate(function: ca.Function | tuple, name: str, folder: str) -> list[str]:
    """Write C for ``function`` (an nlpsol: the functions it calls; a tuple: each of them,
    in one file) into ``folder``; returns the source files' names. An nlpsol with derivative
    functions given as options gets two files, the NLP's own functions and the given ones,
    compiled side by side."""
    cwd = os.getcwd()
    os.chdir(folder)  # the code generators write into the working directory
    try:
        several = isinstance(function, tuple)
        if not several and function.is_a("Nlpsol", True) and _given_derivatives(function):
            # generate_dependencies writes the functions CasADi derives, not those given
            # as options (grad_f, hess_lag): the oracle and every function, by name; each
            # file's helpers carry its own prefix (its name), so the two link together
            parts = {f"{name}_nlp.c": [function.oracle()], f"{name}_derivatives.c": []}
            for oracle_name in function.get_function():
                fn = function.get_function(oracle_name)
                given = fn.class_name() != "SXFunction"
                parts[f"{name}_derivatives.c" if given else f"{name}_nlp.c"].append(fn)
            for source, functions in parts.items():
                code = ca.CodeGenerator(source)
                for fn in functions:
                    code.add(fn)
                code.generate()
            return list(parts)
        source = f"{name}.c"
        if several:
            code = ca.CodeGenerator(source)
            for fn in function:
                code.add(fn)
            code.generate()
        elif function.is_a("Nlpsol", True):
            function.generate_dependencies(source)
        else:
            function.generate(source)
        return [source]
    finally:
        os.chdir(cwd)


def _given_derivatives(solver: ca.Function) -> bool:
    """Whether an nlpsol runs derivative functions given as options (MX functions, where
    CasADi derives SX ones from the NLP's expressions)."""
    return any(solver.get_function(n).class_name() != "SXFunction" for n in solver.get_function())


def _link(job: dict) -> None:
    """Compile ``job["sources"]`` (in ``job["folder"]``) into ``job["library"]`` with its
    record ``job["meta"]``, both appearing atomically (``os.replace``); several sources are
    compiled in parallel, then linked."""
    begin = time.perf_counter()
    folder, library, meta = Path(job["folder"]), Path(job["library"]), Path(job["meta"])
    built = folder / library.name
    cc, flags, sources = job["cc"], job["flags"], [str(folder / s) for s in job["sources"]]
    if len(sources) == 1:
        run = [cc, "-fPIC", "-shared", *flags, sources[0], "-o", str(built)]
        subprocess.run(run, check=True, capture_output=True)
    else:
        objects = [source[:-2] + ".o" for source in sources]
        compiles = [
            subprocess.Popen(
                [cc, "-fPIC", "-c", *flags, source, "-o", obj],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
            )
            for source, obj in zip(sources, objects, strict=True)
        ]
        for proc in compiles:
            _, err = proc.communicate()
            if proc.returncode:
                raise subprocess.CalledProcessError(proc.returncode, proc.args, stderr=err)
        run = [cc, "-fPIC", "-shared", *objects, "-o", str(built)]
        subprocess.run(run, check=True, capture_output=True)
    record = {
        "key": job["key"],
        "sha256": _sha256(built),
        "casadi": ca.__version__,
        "flags": list(job["flags"]),
        "compiler": job["cc"],
        # codegen + compile, wall
        "build_seconds": round(job["codegen_seconds"] + time.perf_counter() - begin, 3),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    tmp_meta = folder / meta.name
    tmp_meta.write_text(json.dumps(record, indent=1))
    os.chmod(built, 0o700)  # whatever the umask: only this user may change them
    os.chmod(tmp_meta, 0o600)
    os.replace(built, library)
    os.replace(tmp_meta, meta)


def _compile(
    function: ca.Function,
    name: str,
    library: Path,
    meta: Path,
    key: str,
    cc: str,
    flags,
    lock: _Lock | None = None,
) -> None:
    """Generate C for ``function`` and build ``library`` (atomically). With ``lock`` (the
    key's, held) the C compiler runs in a detached process that takes the lock over and
    releases it when the library is in place (:func:`_link_in_background`)."""
    begin = time.perf_counter()
    folder = tempfile.mkdtemp(prefix=".build_", dir=library.parent)
    job = {"folder": folder, "library": str(library), "meta": str(meta), "key": key, "cc": cc}
    job["flags"] = list(flags)
    handed_over = False  # the detached compiler removes the folder when it is done
    try:
        job["sources"] = _generate(function, name, folder)
        job["codegen_seconds"] = time.perf_counter() - begin
        if lock is not None:
            fd = lock.hand_over()
            code = "import json, sys; from nbo_casadi.compile import _link_in_background as f"
            subprocess.Popen(
                [sys.executable, "-c", f"{code}; f(json.loads(sys.argv[1]))", json.dumps(job)],
                pass_fds=(fd,),
                start_new_session=True,  # survives this process (and its Ctrl-C)
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            os.close(fd)  # the child holds the lock now
            handed_over = True
            return
        _link(job)
    finally:
        if not handed_over:
            shutil.rmtree(folder, ignore_errors=True)


def _link_in_background(job: dict) -> None:
    """The detached compile of :func:`_compile`: gcc, the record, the atomic rename; the
    build folder removed in any case. The key's lock is released when this process exits."""
    try:
        _link(job)
    finally:
        shutil.rmtree(job["folder"], ignore_errors=True)


def instructions(function: ca.Function) -> int:
    """The SX instructions of ``function``: its own, or for an MX function (the split
    derivatives of a shared-plan NLP) those of every SX function it calls, each once."""
    seen: dict[str, int] = {}

    def visit(fn: ca.Function) -> None:
        if fn.name() in seen:
            return
        if fn.class_name() == "SXFunction":
            seen[fn.name()] = int(fn.n_instructions())
            return
        seen[fn.name()] = 0
        for inner in fn.find_functions(1):
            visit(inner)

    visit(function)
    return sum(seen.values())


def _hessian_instructions(solver: ca.Function) -> int:
    try:
        return instructions(solver.get_function("nlp_hess_l"))
    except RuntimeError:  # no exact Hessian (e.g. limited-memory): judge by the gradient
        return instructions(solver.get_function("nlp_grad_f"))


def _through_cache(
    directory: Path,
    name: str,
    key: str,
    load: Callable[[Path], T],
    build: Callable,
    background: bool = False,
) -> tuple[T | None, bool, bool, Path | None, str]:
    """The cache protocol of every compiled library (module docstring). ``directory`` is
    created private if missing and checked; if it fails the checks or cannot be used, a
    warning says why and this process's private temporary folder is used instead (where
    nothing is built in the background: it goes at exit). Returns (loaded library or None,
    hit, rebuilt, library path, reason when None; reason :data:`BUILDING` or
    :data:`BUILDING_ELSEWHERE`: the library at that path is being compiled)."""
    problem = _private_folder(directory)
    if not problem:
        try:
            return _in_folder(directory, name, key, load, build, background)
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
    directory: Path,
    name: str,
    key: str,
    load: Callable[[Path], T],
    build: Callable,
    background: bool = False,
) -> tuple[T | None, bool, bool, Path | None, str]:
    """The cache protocol in a checked folder, under the key's lock: a cached library whose
    files pass the checks and whose record matches is loaded (a hit); files that fail the
    checks (with a warning), or are corrupt or unloadable, are removed (rebuilt) and
    ``build(library, meta, lock)`` compiles a new one, or returns the reason not to. In the
    background (``background``) the lock is not waited for: held by another process, that
    process is compiling it; ``build`` gets the lock to hand to its detached compiler.
    Raises OSError when the lock or the old files cannot be handled."""
    library, meta = _paths(directory, name, key)
    rebuilt = False
    _remove_stale_builds(directory)
    lock = _Lock(directory / f"{library.stem}.lock", wait=not background)
    with lock:
        if not lock.held:
            return None, False, False, library, BUILDING_ELSEWHERE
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
            reason = build(library, meta, lock if background else None)
            if reason:
                return None, False, rebuilt, library if reason == BUILDING else None, reason
            return load(library), False, rebuilt, library, ""
        except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
            for path in (library, meta):
                path.unlink(missing_ok=True)
            return None, False, rebuilt, None, f"compilation failed: {exc}"


STALE_BUILD_SECONDS = 3600.0  # a build folder this old belongs to a compile that died


def _remove_stale_builds(directory: Path) -> None:
    """Remove ``.build_*`` folders left by compiles that died (killed mid-build): none is
    younger than STALE_BUILD_SECONDS, far beyond any compile."""
    now = time.time()
    for path in directory.glob(".build_*"):
        try:
            old = now - path.stat().st_mtime > STALE_BUILD_SECONDS
            if old and path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
        except OSError:
            pass


def compiled_function(
    function: ca.Function,
    directory: Path | None = None,
    flags: tuple[str, ...] | None = None,
    background: bool = False,
) -> tuple[ca.Function, CompileInfo]:
    """``function`` (an SX Function without derivatives, e.g. the nested objective the fast
    search scores candidates with) as compiled C, cached like the solvers; the function
    itself when there is no compiler or the build fails, or (``background``) while it is
    compiled in the background (``CompileInfo.pending``: see :func:`poll_background`)."""
    (compiled,), info = compiled_functions((function,), directory, flags, background)
    return compiled, info


def load_functions(functions: tuple[ca.Function, ...], library: Path) -> tuple:
    """Each of ``functions`` by its name from the compiled ``library``."""
    return tuple(ca.external(fn.name(), str(library)) for fn in functions)


def compiled_functions(
    functions: tuple[ca.Function, ...],
    directory: Path | None = None,
    flags: tuple[str, ...] | None = None,
    background: bool = False,
) -> tuple[tuple[ca.Function, ...], CompileInfo]:
    """:func:`compiled_function` for several functions at once, in one library (named after
    the first): the compiled functions, or the functions themselves as there."""
    start = time.perf_counter()
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    h = hashlib.sha256()
    h.update(f"nbo_casadi-function-{FORMAT}|casadi-{ca.__version__}|".encode())
    for function in functions:
        h.update(function.serialize().encode())
    h.update(" ".join(flags).encode())
    key, name = h.hexdigest(), functions[0].name()
    cc = find_compiler()
    source = functions[0] if len(functions) == 1 else tuple(functions)

    def build(library: Path, meta: Path, lock: _Lock | None) -> str:
        if cc is None:
            return "no C compiler found (set CC or install gcc)"
        _compile(source, name, library, meta, key, cc, flags, lock)
        return BUILDING if lock is not None else ""

    directory = Path(directory) if directory is not None else cache_dir()
    compiled, hit, rebuilt, library, reason = _through_cache(
        directory, name, key, lambda path: load_functions(functions, path), build, background
    )
    seconds = time.perf_counter() - start
    if compiled is None:
        pending = reason in (BUILDING, BUILDING_ELSEWHERE)
        info = CompileInfo(False, False, rebuilt, key, library, seconds, reason, pending)
        return tuple(functions), info
    return compiled, CompileInfo(True, hit, rebuilt, key, library, seconds)


class _Lock:
    """The exclusive file lock of one cache key (``flock``), waited for or (``wait`` False)
    only tried: ``held`` says whether this process got it."""

    def __init__(self, path: Path, wait: bool = True):
        self.path, self.wait, self.fh, self.held = path, wait, None, False

    def __enter__(self):
        if fcntl is None:
            self.held = True
            return self
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)  # 0600, no symlink
        self.fh = os.open(self.path, flags, 0o600)
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | (0 if self.wait else fcntl.LOCK_NB))
            self.held = True
        except BlockingIOError:
            os.close(self.fh)
            self.fh = None
        except BaseException:
            os.close(self.fh)
            raise
        return self

    def hand_over(self) -> int:
        """The locked descriptor, for a child process to inherit (the lock lives while any
        copy of it is open); this object then no longer unlocks or closes it."""
        if self.fh is None:  # no flock here: nothing to hand over
            return os.open(os.devnull, os.O_RDONLY)
        fd, self.fh = self.fh, None
        return fd

    def __exit__(self, *exc):
        if self.fh is not None:
            fcntl.flock(self.fh, fcntl.LOCK_UN)
            os.close(self.fh)
            self.fh = None


def poll_background(info: CompileInfo, load: Callable[[Path], T]) -> tuple[T | None, CompileInfo]:
    """For a library compiled in the background (``info.pending``): (the loaded library,
    its info) once it is built and passes the cache's checks; (None, info) while it is
    still being built; (None, info no longer pending, with the reason) when that build
    left no valid library."""
    library = info.library
    meta = library.with_suffix(".json")
    lock = _Lock(library.parent / f"{library.stem}.lock", wait=False)
    with lock:
        if not lock.held:
            return None, info
        if not any(_unsafe_file(p) for p in (library, meta)) and _valid(library, meta, info.key):
            try:
                loaded = load(library)
            except RuntimeError as exc:
                return None, replace(info, pending=False, reason=f"cannot load it: {exc}")
            return loaded, replace(info, compiled=True, pending=False, reason="")
    return None, replace(info, pending=False, reason="the background compile left no library")


def compiled_nlpsol(
    name: str,
    nlp: dict,
    options: dict,
    directory: Path | None = None,
    flags: tuple[str, ...] | None = None,
    compiler: str | None = None,
    max_instructions: int | None = None,
    background: bool = False,
) -> tuple[ca.Function, CompileInfo]:
    """An IPOPT solver for ``nlp`` running compiled C: from the cache when a valid library
    is there, else generated, compiled and cached. Falls back to the uncompiled solver (with
    ``CompileInfo.compiled`` False and the reason) when there is no C compiler or the build
    fails, or when the NLP is too large to compile in reasonable time
    (``max_instructions``, default :data:`MAX_COMPILE_INSTRUCTIONS`). With ``background``
    the compiler runs detached and the uncompiled solver is returned meanwhile
    (``CompileInfo.pending``: see :func:`poll_background`)."""
    start = time.perf_counter()
    flags = DEFAULT_FLAGS if flags is None else tuple(flags)
    if max_instructions is None:
        max_instructions = MAX_COMPILE_INSTRUCTIONS
    key = structure_key(nlp, options, flags)
    directory = Path(directory) if directory is not None else cache_dir()
    cc = compiler or find_compiler()
    uncompiled: ca.Function | None = None  # built once, for the size check and the fallback

    def build(library: Path, meta: Path, lock: _Lock | None) -> str:
        nonlocal uncompiled
        if cc is None:
            return "no C compiler found (set CC or install gcc)"
        uncompiled = ca.nlpsol(name, "ipopt", nlp, options)
        size = _hessian_instructions(uncompiled)
        if size > max_instructions:
            return f"too large to compile ({size} Hessian instructions > {max_instructions})"
        how = (
            "in the background, solving uncompiled meanwhile (NBO_COMPILE=wait waits for it)"
            if lock is not None
            else "once"
        )
        print(
            f"nbo_casadi: compiling an NLP to C {how} ({size} Hessian instructions; cached"
            f" in {library.parent}; NBO_COMPILE=0 skips it) ...",
            file=sys.stderr,
            flush=True,
        )
        _compile(uncompiled, name, library, meta, key, cc, flags, lock)
        return BUILDING if lock is not None else ""

    solver, hit, rebuilt, library, reason = _through_cache(
        directory,
        name,
        key,
        lambda path: ca.nlpsol(name, "ipopt", str(path), library_options(options)),
        build,
        background,
    )
    seconds = time.perf_counter() - start
    if solver is None:
        solver = uncompiled if uncompiled is not None else ca.nlpsol(name, "ipopt", nlp, options)
        pending = reason in (BUILDING, BUILDING_ELSEWHERE)
        return solver, CompileInfo(False, False, rebuilt, key, library, seconds, reason, pending)
    return solver, CompileInfo(True, hit, rebuilt, key, library, seconds)


def background_allowed() -> bool:
    """Whether this process compiles in the background (``NBO_COMPILE``, and file locks to
    hand over: POSIX)."""
    return compile_mode() == "background" and fcntl is not None


class LazySolver:
    """A solver that is created on its first call: compiled when :func:`compile_enabled`,
    else plain. Problems that are built but never solved (e.g. the world-frame problem of a
    fast search, which solves in the agent frame) then never pay for a compilation. While
    its library is compiled in the background it solves uncompiled and looks for the
    library every POLL_SECONDS, switching to it between two solves.
    Behaves like the ``casadi.Function`` it wraps (calls and attributes are forwarded)."""

    def __init__(self, name: str, nlp: dict, options: dict, compiled: bool | None = None):
        self.name, self.nlp, self.options = name, nlp, options
        self.compiled = compile_enabled() if compiled is None else compiled
        self._solver: ca.Function | None = None
        self.info: CompileInfo | None = None
        self._next_poll = 0.0

    @property
    def function(self) -> ca.Function:
        if self._solver is None:
            if self.compiled:
                self._solver, self.info = compiled_nlpsol(
                    self.name, self.nlp, self.options, background=background_allowed()
                )
                self._next_poll = time.monotonic() + POLL_SECONDS
            else:
                self._solver = ca.nlpsol(self.name, "ipopt", self.nlp, self.options)
        return self._solver

    def _poll(self) -> None:
        """Switch to the library compiled in the background, once it is there."""
        self._next_poll = time.monotonic() + POLL_SECONDS
        loaded, self.info = poll_background(
            self.info,
            lambda path: ca.nlpsol(self.name, "ipopt", str(path), library_options(self.options)),
        )
        if loaded is not None:
            self._solver = loaded

    def __call__(self, *args, **kwargs):
        solver = self.function
        if self.info is not None and self.info.pending and time.monotonic() >= self._next_poll:
            self._poll()
            solver = self._solver
        return solver(*args, **kwargs)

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
        self._source: str | None = None  # the library it runs, None: uncompiled

    @property
    def function(self) -> ca.Function:
        library = None
        if isinstance(self.base, LazySolver):
            _ = self.base.function  # compiles or loads the library, once
            info = self.base.info
            if info is not None and info.compiled:
                library = str(info.library)
        if self._solver is None or library != self._source:  # first call, or base compiled
            name = self.base.name if isinstance(self.base, LazySolver) else self.base.name()
            if library is None:
                solver = ca.nlpsol(name, "ipopt", self.nlp, self.options)
            else:
                solver = ca.nlpsol(name, "ipopt", library, library_options(self.options))
            self._solver, self._source = solver, library
        return self._solver

    def __call__(self, *args, **kwargs):
        return self.function(*args, **kwargs)

    def __getattr__(self, attr):
        if attr.startswith("_"):
            raise AttributeError(attr)
        return getattr(self.function, attr)
