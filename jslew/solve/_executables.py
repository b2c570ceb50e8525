"""The CLI's cache of compiled programs keyed by what they are traced from.

JAX's persistent compilation cache (`jslew.solve._compile.use_persistent_cache`) saves
a command its compiles, not its tracing: its key is the lowered program, so a process
traces and lowers every program before it can look one up (about 1.4 s of a warm
`jslew fit`'s first call: `benchmarks/README.md`, fit). This cache is keyed by what
the program is traced *from*, so a hit skips the tracing, the lowering and the compile:

- the code: a hash of the source of the packages `jslew` and (where imported)
  `fitting`, and the versions of Python, JAX, jaxlib, equinox, diffrax, optimistix,
  lineax and numpy;
- the machine and the settings that change a trace: the backend, its devices' kind,
  `XLA_FLAGS`, `COMPILER_OPTIONS`, JAX's `jax_enable_x64` and equinox's
  `EQX_ON_ERROR` mode (`jslew.solve._host_checks`);
- the call: the function's qualified name, and every argument, walked as a pytree
  down to its leaves: an array leaf by its shape, dtype and weak type (the program's
  input), every other leaf and every static field by its value (`_fingerprint`).

A value the walk cannot state exactly (an object of a type it does not know, a
function from outside the packages above or JAX's stack) makes the call an ordinary
`equinox.filter_jit` call, neither read from nor written to the cache: a key that
missed part of what a program depends on would run a program traced from other code.
So does a call with traced or multi-device arguments, and a program that cannot be
serialized (host callbacks, effects, hoisted constants). A file that cannot be read
back (another format, a truncated write) is a miss; entries are written whole or not
at all (a temporary file renamed into place) and only ever replaced by a program for
the same key. A hit is the same program the miss compiled: its inputs are checked
against the program's (shapes and dtypes) by `jax.stages.Compiled` on every call.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import functools
import hashlib
import importlib.metadata
import os
import pickle
import sys
import tempfile
import threading
import types
import zlib
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

from ._compiler_options import COMPILER_OPTIONS
from ._host_checks import check_mode

#: Bumped when the entries' layout or the key's recipe changes.
FORMAT = "jslew-programs-1"

#: The packages whose functions and classes the key may name: their code is in the key
#: (as a source hash or a version), so a name stands for its code.
_CODE = ("jslew", "fitting")
_VERSIONED = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy")
_PLAIN = ("builtins", "operator", "math", "functools", "jaxtyping", "typing")

#: JAX's settings that change what a program traces to.
_JAX_SETTINGS = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_numpy_rank_promotion",
    "jax_numpy_dtype_promotion",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
)

_folder: Path | None = None
_memory: dict[str, tuple] = {}
_finding = threading.Lock()


class _Refused(Exception):
    """The walk met a value it cannot state exactly: no caching for this call."""


def use_executable_cache(folder: str | os.PathLike | None) -> None:
    """Keep host-called programs (`jslew.internal.filter_jit`) in `folder` and load them
    from there (None: off). The folder is made readable by its owner only: an entry is
    code this process runs."""
    global _folder
    if folder is None:
        _folder = None
        return
    path = Path(folder)
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    _folder = path


#: `jax.monitoring` events, one per call through the cache: a program loaded from the
#: folder, compiled (and written where it can be), or a call the key cannot state.
LOADED, COMPILED, REFUSED = (f"/jslew/programs/{e}" for e in ("loaded", "compiled", "refused"))


def cached_call(fun, jitted, args, kwargs):
    """`jitted(*args, **kwargs)` (`jitted` is `fun` under `equinox.filter_jit`), through
    the cache where it is on and the call can be keyed; the same outputs either way."""
    if _folder is None:
        return jitted(*args, **kwargs)
    try:
        key = _key(fun, args, kwargs)
    except _Refused:
        jax.monitoring.record_event(REFUSED)
        return jitted(*args, **kwargs)
    dynamic = eqx.filter((args, kwargs), eqx.is_array)
    entry = _memory.get(key)
    if entry is None:
        # One thread at a time finds or makes a program (the loop's refits run on
        # threads and share one): the others wait for it rather than compile it again,
        # and `_without_jax_cache` switches a process-wide setting.
        with _finding:
            entry = _memory.get(key)
            if entry is None:
                entry = _load(key, dynamic)
                if entry is not None:
                    jax.monitoring.record_event(LOADED)
            if entry is None:
                entry = _compile(fun, args, kwargs, key)
                jax.monitoring.record_event(COMPILED)
        if entry is None:
            return jitted(*args, **kwargs)
    compiled, out_static = entry
    return eqx.combine(compiled(dynamic), out_static)


# -- the key ---------------------------------------------------------------------------


def _key(fun, args, kwargs) -> str:
    parts = [FORMAT, _environment(tuple(p for p in _CODE if p in sys.modules)), _trace_settings()]
    _fingerprint((fun, args, kwargs), parts, set())
    return hashlib.sha256("\x1f".join(parts).encode()).hexdigest()


@functools.cache
def _source_hash(package: str) -> str:
    module = sys.modules.get(package)
    root = Path(module.__file__).parent if module and getattr(module, "__file__", None) else None
    if root is None:
        return f"{package}:absent"
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return f"{package}:{h.hexdigest()}"


@functools.cache
def _environment(packages: tuple[str, ...]) -> str:
    versions = []
    for name in _VERSIONED:
        try:
            versions.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{name}=absent")
    code = [_source_hash(p) for p in packages]
    return ";".join([sys.version, *versions, *code])


def _trace_settings() -> str:
    devices = jax.devices()
    return ";".join(
        [
            jax.default_backend(),
            devices[0].device_kind,
            str(len(devices)),
            os.environ.get("XLA_FLAGS", ""),
            repr(sorted(COMPILER_OPTIONS.items())),
            *(f"{name}={getattr(jax.config, name, None)}" for name in _JAX_SETTINGS),
            f"eqx={check_mode()}",
        ]
    )


def _qualified(obj) -> str:
    module = getattr(obj, "__module__", None) or ""
    top = module.split(".")[0]
    if top not in _CODE + _VERSIONED + _PLAIN:
        raise _Refused(module)
    qualname = getattr(obj, "__qualname__", None)
    if qualname is None or (isinstance(obj, type) and "<locals>" in qualname):
        raise _Refused(repr(obj))  # a class made at run time: its name is not its code
    return f"{module}.{qualname}"


def _code(code: types.CodeType) -> str:
    """A function's byte code, names and constants (nested functions' code included)."""
    consts = [_code(c) if isinstance(c, types.CodeType) else repr(c) for c in code.co_consts]
    h = hashlib.sha256(code.co_code)
    h.update(repr((code.co_names, code.co_varnames, code.co_freevars, consts)).encode())
    return h.hexdigest()


def _fingerprint(x, out: list, seen: set) -> None:
    """Append to `out` a statement of `x` exact enough that two values with the same
    statement trace to the same program (arrays: their aval only); `_Refused` where
    that cannot be said."""
    t = type(x)
    if x is None or t in (bool, int, float, complex, str, bytes):
        out.append(f"{t.__name__}:{x!r}")
        return
    if isinstance(x, jax.core.Tracer):
        raise _Refused("traced argument")
    if isinstance(x, jax.Array):
        if len(x.sharding.device_set) != 1 or x.sharding.device_set != {jax.devices()[0]}:
            raise _Refused("an array not on the default device")
        out.append(f"array:{x.dtype}{x.shape}:{x.weak_type}")
        return
    if isinstance(x, (np.ndarray, np.generic)):
        out.append(f"array:{x.dtype}{np.shape(x)}:False")
        return
    if id(x) in seen:
        raise _Refused("a cycle")
    seen = seen | {id(x)}
    if isinstance(x, enum.Enum):
        out.append(f"enum:{_qualified(t)}.{x.name}")
    elif isinstance(x, type):
        out.append(f"type:{_qualified(x)}")
    elif isinstance(x, (tuple, list)):
        out.append(f"seq:{_qualified(t)}:{len(x)}")
        for item in x:
            _fingerprint(item, out, seen)
    elif isinstance(x, dict):
        out.append(f"dict:{_qualified(t)}:{len(x)}")
        for k, v in x.items():
            _fingerprint(k, out, seen)
            _fingerprint(v, out, seen)
    elif isinstance(x, (set, frozenset)):
        items = []
        for item in x:
            sub: list = []
            _fingerprint(item, sub, seen)
            items.append("\x1e".join(sub))
        out.append(f"set:{t.__name__}:" + "\x1d".join(sorted(items)))
    elif isinstance(x, functools.partial):
        out.append("partial")
        _fingerprint((x.func, x.args, x.keywords), out, seen)
    elif isinstance(x, types.MethodType):
        out.append("method")
        _fingerprint((x.__func__, x.__self__), out, seen)
    elif isinstance(x, types.FunctionType):
        # The packages' source or version is in the key; the function's own code tells
        # apart lambdas and inner functions of one name, and what it was made with at
        # run time (defaults, closure) is stated.
        out.append(f"function:{_qualified(x)}:{_code(x.__code__)}")
        _fingerprint((x.__defaults__, x.__kwdefaults__), out, seen)
        for cell in x.__closure__ or ():
            try:
                value = cell.cell_contents
            except ValueError:  # an empty cell
                value = None
            _fingerprint(value, out, seen)
    elif isinstance(x, types.BuiltinFunctionType):
        out.append(f"builtin:{_qualified(x)}")
    elif dataclasses.is_dataclass(x):  # equinox Modules: every field, static or not
        out.append(f"dataclass:{_qualified(t)}")
        for field in dataclasses.fields(x):
            out.append(field.name)
            _fingerprint(getattr(x, field.name, None), out, seen)
    else:
        raise _Refused(f"a {t.__module__}.{t.__qualname__}")


# -- entries ---------------------------------------------------------------------------


def _compile(fun, args, kwargs, key: str):
    """Trace, lower and compile `fun` for this call, keep it in memory and write it to
    the folder; None where it is left to `jitted` (and so to JAX's cache): a call
    `jax.jit` refuses, or a program marked before as one that cannot be written."""
    from jax.experimental import serialize_executable

    if (_folder / f"{key}.jax").exists():
        return None
    dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
    box = []

    def flat(dyn):
        a, k = eqx.combine(dyn, static)
        out_dyn, out_static = eqx.partition(fun(*a, **k), eqx.is_array)
        box.append(out_static)
        return out_dyn

    try:
        lowered = jax.jit(flat, compiler_options=COMPILER_OPTIONS).lower(dynamic)
    except Exception:  # refused by jax.jit where filter_jit would take it: filter_jit's turn
        return None
    with _without_jax_cache():
        compiled = lowered.compile()
    entry = (compiled, box[0])
    _memory[key] = entry
    unloaded = getattr(compiled._executable, "_unloaded_executable", None)
    try:
        if (
            unloaded is None
            or getattr(unloaded, "host_callbacks", None)
            or getattr(unloaded, "ordered_effects", None)
            or getattr(unloaded, "unordered_effects", None)
        ):
            raise ValueError("a program that calls the host")
        payload, _, out_tree = serialize_executable.serialize(compiled)
        # Tree structures are stored as instances (placeholders for the leaves) and
        # rebuilt on load: a pickled structure of equinox Modules loses the identity of
        # equinox's sentinel for static fields, and does not unflatten.
        out_template = jax.tree_util.tree_unflatten(out_tree, [0] * out_tree.num_leaves)
        data = zlib.compress(pickle.dumps((FORMAT, key, payload, out_template, box[0])), 1)
    except Exception:  # not serializable (constants, callbacks): JAX's cache's from now on
        _write(_folder / f"{key}.jax", b"")
        return entry
    _write(_folder / f"{key}.program", data)
    return entry


@contextlib.contextmanager
def _without_jax_cache():
    """JAX's persistent cache off for the block. An executable JAX loaded from that
    cache serializes without its kernels (a program that fails when loaded again, in
    another process: "Function ..._kernel not found", seen on XLA:CPU), so the programs
    this module writes are compiled afresh. JAX decides once whether it uses its cache
    (`reset_cache` makes it decide again, before the block and after)."""
    from jax.experimental.compilation_cache import compilation_cache

    before = jax.config.jax_enable_compilation_cache
    jax.config.update("jax_enable_compilation_cache", False)
    compilation_cache.reset_cache()
    try:
        yield
    finally:
        jax.config.update("jax_enable_compilation_cache", before)
        compilation_cache.reset_cache()


def _load(key: str, dynamic):
    """The entry for `key` from the folder (None where absent or unreadable); `dynamic`,
    the call's array arguments, gives the program's input structure."""
    from jax.experimental import serialize_executable

    path = _folder / f"{key}.program"
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if not _custom_calls_ready():
        return None
    try:
        fmt, stored_key, payload, out_template, out_static = pickle.loads(zlib.decompress(data))
        if fmt != FORMAT or stored_key != key:
            return None
        in_tree = jax.tree_util.tree_structure(((dynamic,), {}))
        out_tree = jax.tree_util.tree_structure(out_template)
        compiled = serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
    except Exception:  # another format, a truncated file: a miss, rewritten on compile
        return None
    entry = (compiled, out_static)
    _memory[key] = entry
    return entry


def _custom_calls_ready() -> bool:
    """Whether the custom calls a loaded program may make are ready in this process.
    jaxlib's LAPACK kernels (lineax's QR, the eigensolvers) find their routines when a
    program using them is first lowered; a process that loads such a program without
    having lowered one would call through unset pointers (a crash, seen). Their
    initialiser is JAX's internal `jax._src.lax.linalg.initialize_lapack`: without it,
    nothing is loaded (every call traces, as with the cache off)."""
    if jax.default_backend() != "cpu":
        return True
    try:
        from jax._src.lax.linalg import initialize_lapack
    except ImportError:
        return False
    initialize_lapack()
    return True


def _write(path: Path, data: bytes) -> None:
    """Write `path` whole or not at all; a folder that cannot be written costs the time."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".program")
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
