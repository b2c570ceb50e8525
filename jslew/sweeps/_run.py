"""Running a sweep: chunks of samples through one compiled, batched, sharded
program, locally or as Dask tasks, each chunk persisted as it finishes.

- **Chunks.** A chunk of `chunk_size` samples is one compiled program, per chunk
  size: by default (`SweepConfig.resolved_batching` `"lockstep"`) the chunk solved
  as one system whose members share steps (`sweep_function(batch=True)`), with
  `vmap` the per-sample function vmapped over it. The last chunk is padded with
  copies of its last sample to the same size (the padding rows are computed and
  dropped, never written; a copy adds nothing to a lockstep chunk's error norm), so
  a sweep compiles once. A lockstep chunk that reaches `max_steps` is solved again
  with `vmap` (compiled then), so that only its samples that need more steps fail.
- **Devices.** A chunk is split across every local device along its sample axis:
  `shard_map` (each device runs its own batched solve, whose adaptive loop stops
  when *its* samples are done; with lockstep each device's part takes its own
  steps) or `jit` with a `NamedSharding` on the inputs and
  outputs (XLA partitions one program; the loop's stopping test becomes a
  cross-device reduction, so every device steps until the slowest sample of the
  whole chunk is done). `sharding = "auto"` takes `shard_map`, the faster in
  median and the steadier (`benchmarks/README.md`, "sweep").
- **Dask.** Chunks need no communication, so each is one task
  (`client.submit`, `retries=config.retries`); a worker compiles the program once
  per process, computes, writes the chunk file into the shared output folder and
  returns a few numbers with the file's sha256, which the client records in the
  manifest. A task whose chunk file already exists and passes the store's check
  returns at once, so a re-run task (lost worker, retry) is free and harmless.
- **Resume.** The sample table and the config must be those the sweep was started
  with (their sha256 in the manifest, `jslew.sweeps._store`), else the resume is
  refused naming the file that changed. Only chunks whose files pass the store's
  check (readable, of this sweep, matching the checksum recorded in the manifest)
  count as done; every other is reported by name and recomputed.
- **Refused before any work** (one line each): a config whose swept parameters
  cannot act (`check_parameters_act`), a memory estimate over the limit (made
  from counts, never by allocating), a scheduler that is not a Dask address or
  does not answer as one within its timeout (`jslew.sweeps._scheduler`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec, SingleDeviceSharding

from .._exceptions import InvalidInput
from ..io._atomic import check_folder_target
from ..solve._compile import COMPILER_OPTIONS
from ..solve._memory import DEFAULT_MAX_MEMORY, check_memory
from ..solve._status import MAX_STEPS_REACHED
from ._config import _RESULT_SECTIONS, SweepConfig
from ._distributions import draw_samples
from ._scheduler import DEFAULT_SCHEDULER_TIMEOUT, open_client
from ._store import SWEEP_FILES, SweepStore
from ._summaries import (
    SUMMARIES,
    check_parameters_act,
    grid_size,
    resolve_eig,
    sweep_function,
    trace_size,
)

#: The sharding `auto` takes on several devices: the faster in median and the
#: steadier on a busy host in 4 runs on a 2-core VM (benchmarks/README.md, "sweep").
DEFAULT_SHARDING = "shard_map"
#: Largest chunk per device that `memory_mb` may choose, by platform. On CPU the
#: throughput of a chunk, lockstep or vmapped, peaks near 256 samples and falls beyond
#: (the batch's states leave the cache: benchmarks/README.md); on other platforms the cap
#: is wide, for accelerators, which favour wide batches (not benchmarked).
MAX_AUTO_CHUNK = {"cpu": 256}
MAX_AUTO_CHUNK_OTHER = 16384


def _state_size(config: SweepConfig) -> int:
    from ._summaries import build_model

    model = build_model(config)
    from ..model._vector_field import initial_state

    leaves = jax.tree_util.tree_leaves(initial_state(model, 0.0))
    return int(sum(np.size(x) for x in leaves))


def bytes_per_sample(config: SweepConfig) -> int:
    """A generous estimate of one sample's working memory in a chunk: the saved
    states (three copies: solver buffer, masked, outputs), the channels and the
    drag power on the summary grid, times $1 + P$ with sensitivities (one tangent
    per swept parameter), times 2 for XLA's temporaries."""
    t = grid_size(config)
    s = _state_size(config)
    per = 8 * t * (3 * s + 2 * (config.n_modes + 5) + 4)
    if config.sensitivities:
        per *= 1 + len(config.parameters)
    return 2 * per + 4096


def sweep_bytes(config: SweepConfig, chunk_size: int) -> int:
    """A generous estimate of a whole sweep's memory in the process that runs it: the
    samples (drawn, a design and its copies: 4 x P numbers a sample), the result table
    at the end (every chunk read back, concatenated, as a DataFrame and as a parquet
    table: 5 copies of the summaries, flags, parameters and sensitivities, and of the
    decimated traces in long format), and one chunk's working memory
    (`bytes_per_sample`)."""
    n, p = config.n_samples, len(config.parameters)
    columns = 11 + p + (len(SUMMARIES) * p if config.sensitivities else 0)
    if config.trace_channels:
        columns += (2 + len(config.trace_channels)) * trace_size(config)
    return 8 * n * (4 * p + 5 * columns) + chunk_size * bytes_per_sample(config)


def check_sweep_memory(config: SweepConfig, chunk_size: int, limit: int | None) -> None:
    """Refuse a sweep whose `sweep_bytes` exceed `limit` (bytes; `None`: no limit)."""
    check_memory(
        f"{config.source}: the sweep of {config.n_samples} samples",
        sweep_bytes(config, chunk_size),
        limit,
        f"lower [sampling] n_samples or [simulation] rate x t_end ({grid_size(config):.3g} "
        "grid points a sample), keep fewer [output] trace_channels or a larger trace_every",
    )


def local_devices() -> list:
    return list(jax.local_devices())


def choose_chunk_size(config: SweepConfig, n_devices: int, platform: str = "cpu") -> int:
    """`config.chunk_size`, or the most samples that fit `memory_mb` (at most
    `MAX_AUTO_CHUNK` per device), a multiple of `n_devices`, no bigger than the
    sweep needs."""
    n = config.n_samples
    if config.chunk_size:
        size = config.chunk_size
    else:
        cap = MAX_AUTO_CHUNK.get(platform, MAX_AUTO_CHUNK_OTHER) * n_devices
        size = int(config.memory_mb * 2**20 // bytes_per_sample(config))
        size = max(1, min(size, cap))
    size = min(size, -(-n // n_devices) * n_devices)
    return max(n_devices, size // n_devices * n_devices)


@dataclasses.dataclass
class ChunkRunner:
    """The compiled program(s) for one chunk size: `runner(params)` with `params`
    `(k, P)`, `k <= chunk_size`, returns numpy results for those `k` samples.

    One program on one device; sharded over several devices, the solve is one
    sharded program and the first mode (LAPACK `eig`) a second, one-device one.

    With lockstep batching a chunk that reaches `max_steps` fails as a whole, so it
    is solved again by `fallback()`, the same sweep with `batching = "vmap"`
    (compiled on first need): only the samples that need more steps fail, as they
    would with `vmap`."""

    chunk_size: int
    sharding: str
    devices: tuple
    compile_s: float
    _programs: tuple  # ((compiled, input sharding), ...)
    fallback: Callable[[], ChunkRunner] | None = None

    def dispatch(self, params: np.ndarray):
        """Start a chunk (asynchronously); `collect` its result."""
        params = np.asarray(params, dtype=np.float64)
        k = params.shape[0]
        if not 1 <= k <= self.chunk_size:
            raise InvalidInput(f"chunk of {k} samples: must be 1..{self.chunk_size}")
        pad = self.chunk_size - k
        if pad:  # padding rows: copies of the last sample, computed and dropped
            params = np.concatenate([params, np.repeat(params[-1:], pad, axis=0)])
        outs = [run(jax.device_put(params, sharding)) for run, sharding in self._programs]
        return k, params, outs

    def collect(self, pending) -> dict[str, np.ndarray]:
        k, params, outs = pending
        res = {name: np.asarray(v)[:k] for out in outs for name, v in out.items()}
        if self.fallback is not None and np.any(res["status"] == MAX_STEPS_REACHED):
            res = self.fallback()(params[:k])
        return res

    def __call__(self, params: np.ndarray) -> dict[str, np.ndarray]:
        return self.collect(self.dispatch(params))


_RUNNERS: dict[tuple, ChunkRunner] = {}


def resolve_sharding(sharding: str, n_devices: int) -> str:
    if n_devices == 1:
        return "none"
    return DEFAULT_SHARDING if sharding == "auto" else sharding


def chunk_runner(
    config: SweepConfig,
    chunk_size: int,
    *,
    sharding: str | None = None,
    devices: list | None = None,
) -> ChunkRunner:
    """Compile (once per process and setting) the vmapped per-sample function for
    chunks of `chunk_size` samples, split across `devices` (default: every local
    device) by `sharding` (default `config.sharding`)."""
    if devices is None:  # as many local devices as divide the chunk evenly
        devices = local_devices()
        devices = devices[: max(k for k in range(1, len(devices) + 1) if chunk_size % k == 0)]
    devices = list(devices)
    sharding = resolve_sharding(config.sharding if sharding is None else sharding, len(devices))
    if sharding == "none":
        devices = devices[:1]
    if sharding not in ("none", "shard_map", "jit"):
        raise InvalidInput(f"sharding = {sharding!r}: must be one of auto, shard_map, jit, none")
    if chunk_size % len(devices):
        raise InvalidInput(
            f"chunk_size = {chunk_size}: must be a multiple of the {len(devices)} devices"
        )
    eig = resolve_eig(config.eig)
    key = (
        config.fingerprint(),
        eig,
        chunk_size,
        sharding,
        tuple(d.id for d in devices),
        devices[0].platform,
    )
    if key in _RUNNERS:
        return _RUNNERS[key]
    n_par = len(config.parameters)
    one = SingleDeviceSharding(devices[0])

    def batched(part):
        if config.resolved_batching == "lockstep":
            return sweep_function(config, eig=eig, part=part, batch=True)
        return jax.vmap(sweep_function(config, eig=eig, part=part))

    if sharding == "none":
        jobs = [(jax.jit(batched("all"), compiler_options=COMPILER_OPTIONS), one)]
    else:
        mesh = Mesh(np.asarray(devices), ("batch",))
        split = NamedSharding(mesh, PartitionSpec("batch"))
        solve = batched("trajectory")
        if sharding == "shard_map":
            spec = PartitionSpec("batch")
            solve = jax.shard_map(solve, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)
            jobs = [(jax.jit(solve, compiler_options=COMPILER_OPTIONS), split)]
        else:
            jobs = [
                (
                    jax.jit(
                        solve,
                        in_shardings=split,
                        out_shardings=split,
                        compiler_options=COMPILER_OPTIONS,
                    ),
                    split,
                )
            ]
        jobs.append(
            (
                jax.jit(
                    jax.vmap(sweep_function(config, eig=eig, part="linear")),
                    compiler_options=COMPILER_OPTIONS,
                ),
                one,
            )
        )
    t0 = time.perf_counter()
    programs = tuple(
        (
            jitted.lower(
                jax.ShapeDtypeStruct((chunk_size, n_par), np.float64, sharding=sh)
            ).compile(),
            sh,
        )
        for jitted, sh in jobs
    )
    fallback = None
    if config.resolved_batching == "lockstep":
        vmap = config.replace(batching="vmap")

        def fallback():
            return chunk_runner(vmap, chunk_size, sharding=sharding, devices=devices)

    runner = ChunkRunner(
        chunk_size=chunk_size,
        sharding=sharding,
        devices=tuple(devices),
        compile_s=time.perf_counter() - t0,
        _programs=programs,
        fallback=fallback,
    )
    _RUNNERS[key] = runner
    return runner


# -- the sweep ----------------------------------------------------------------------


def _first_difference(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{prefix}{k}"
            d = _first_difference(a[k], b[k], f"{prefix}{k}.")
            if d:
                return d
        return None
    return None if a == b else prefix.rstrip(".")


def _result_view(config: SweepConfig) -> dict:
    """The sections that make a sweep's results, as the fingerprint sees them
    (`batching` resolved)."""
    d = config.to_dict()
    d["simulation"]["batching"] = config.resolved_batching
    return {k: d[k] for k in _RESULT_SECTIONS}


def _lookup(d, key: str):
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return "(absent)"
        d = d[part]
    return repr(d)


def _config_change(config: SweepConfig, stored: SweepConfig, store: SweepStore) -> str:
    """One line: which key of `config` differs from the config `store` was started
    with, and how."""
    old, new = _result_view(stored), _result_view(config)
    key = _first_difference(old, new) or "?"
    return (
        f"{config.source}: differs from the config {store.root} was started with (key "
        f"'{key}' differs: {_lookup(old, key)} there, {_lookup(new, key)} here); a resumed "
        "sweep must keep every section but [run]"
    )


def _chunk_indices(chunk: int, chunk_size: int, n: int) -> np.ndarray:
    return np.arange(chunk * chunk_size, min((chunk + 1) * chunk_size, n))


def _progress(total: int, initial: int, progress: bool | None):
    from tqdm.auto import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="sample",
        desc="sweep",
        smoothing=0.1,
        disable=None if progress is None else not progress,
        file=sys.stderr,
    )


def _open(config, store, resume, samples, devices, log, max_memory):
    if store.exists():
        if not resume:
            raise InvalidInput(
                f"{store.root}: holds a sweep already; resume it (--resume) or "
                "choose another output folder"
            )
        # A resume trusts nothing altered (`jslew.sweeps._store`): the manifest's own
        # config, the config given, then the sample table.
        store.check_config()
        stored = store.config()
        if config is None:
            config = stored
        elif config.fingerprint() != store.manifest()["fingerprint"]:
            raise InvalidInput(_config_change(config, stored, store))
        check_sweep_memory(config, store.manifest()["chunk_size"], max_memory)
        check_parameters_act(config)
        if store.legacy:
            store.upgrade_legacy(config, log)
        stored_samples = store.samples()
        if samples is not None and not np.array_equal(
            np.asarray(samples, dtype=np.float64), stored_samples
        ):
            raise InvalidInput(
                f"samples: differ from {store.samples_path}, the table the sweep was "
                "started with; resume without samples=, or start again in another folder"
            )
        return config, store.manifest(), stored_samples
    if config is None:
        raise InvalidInput(f"{store.root}: holds no sweep to resume; give a config")
    chunk_size = choose_chunk_size(config, len(devices), devices[0].platform)
    check_sweep_memory(config, chunk_size, max_memory)
    check_parameters_act(config)
    if samples is None:
        samples = draw_samples(
            config.parameters, config.n_samples, method=config.method, seed=config.seed
        )
    else:
        samples = np.asarray(samples, dtype=np.float64)
        want = (config.n_samples, len(config.parameters))
        if samples.shape != want:
            raise InvalidInput(f"samples has shape {samples.shape}: must be {want}")
    manifest = store.create(config, samples, chunk_size)
    log(
        f"sweep: {config.n_samples} samples of {', '.join(config.parameter_names)} "
        f"in {manifest['n_chunks']} chunks of {chunk_size} -> {store.root}"
    )
    return config, manifest, samples


def run_sweep(
    config: SweepConfig | str | Path | None,
    out_dir: str | Path,
    *,
    resume: bool = False,
    scheduler=None,
    progress: bool | None = None,
    samples: np.ndarray | None = None,
    max_chunks: int | None = None,
    log: Callable[[str], None] | None = None,
    max_memory: int | None = DEFAULT_MAX_MEMORY,
    scheduler_timeout: float = DEFAULT_SCHEDULER_TIMEOUT,
):
    """Run (or resume) a Monte Carlo sweep and write its results to `out_dir`.

    **Arguments:**

    - `config`: a `SweepConfig` or the path of its TOML file; `None` to resume the
      sweep in `out_dir` with its stored config.
    - `out_dir`: the sweep's folder (see `jslew.sweeps._store`); with Dask it must
      be on storage every worker sees, at the same path.
    - `resume`: continue the sweep in `out_dir`, skipping finished chunks (an empty
      folder simply starts). Without it an existing sweep is an error.
    - `scheduler`: `None` runs here, on every local device; a Dask scheduler address
      (`"tcp://host:8786"`), a scheduler file (`*.json`) or a
      `distributed.Client` runs each chunk as a task on that cluster. An address
      (or a file's) that is not a Dask address, or whose service does not answer as
      a scheduler within `scheduler_timeout`, is refused in one line before any file
      is written (`jslew.sweeps._scheduler`).
    - `progress`: show a progress bar (samples/s, ETA); `None`: when stderr is a
      terminal.
    - `samples`: your own design, `(n_samples, P)` in the order of
      `config.parameters`, instead of drawing one.
    - `max_chunks`: compute at most this many chunks, then return `None` without
      writing the table (a time-boxed job; resume later).
    - `log`: a callable for one-line messages (default: none).
    - `max_memory`: bytes; a sweep whose memory estimate (`sweep_bytes`: samples,
      result table, one chunk) exceeds it is refused before anything is drawn or
      written (`None`: no limit).
    - `scheduler_timeout`: seconds to reach the scheduler and hear it answer
      (default `DEFAULT_SCHEDULER_TIMEOUT`, 30 s).

    **Returns:** the result table as a `pandas.DataFrame` (also in
    `out_dir/sweep.parquet`), or `None` when `max_chunks` stopped it early.
    """
    log = log or (lambda msg: None)
    if isinstance(config, (str, Path)):
        config = SweepConfig.from_toml(config)
    check_folder_target(out_dir, SWEEP_FILES)
    # The cluster first: a sweep that cannot start leaves no folder behind.
    client, own = (None, False)
    if scheduler is not None:
        client, own = open_client(scheduler, scheduler_timeout)
    try:
        return _sweep(
            config, out_dir, resume, client, progress, samples, max_chunks, log, max_memory
        )
    finally:
        if own:
            client.close()


def _sweep(config, out_dir, resume, client, progress, samples, max_chunks, log, max_memory):
    store = SweepStore(out_dir)
    devices = local_devices()
    config, manifest, samples = _open(config, store, resume, samples, devices, log, max_memory)
    n, cs, fp = manifest["n_samples"], manifest["chunk_size"], manifest["fingerprint"]
    done = store.verified(log)
    todo = [c for c in range(manifest["n_chunks"]) if c not in done]
    if done:
        log(f"sweep: resuming, {len(done)} of {manifest['n_chunks']} chunks done")
    if max_chunks is not None:
        todo = todo[:max_chunks]
    initial = n - sum(
        _chunk_indices(c, cs, n).size for c in range(manifest["n_chunks"]) if c not in done
    )
    runner = None
    if client is None and todo:
        runner = chunk_runner(config, cs)  # compile before the clock starts
        log(
            f"sweep: compiled for {cs} samples on {len(runner.devices)} "
            f"{runner.devices[0].platform} device(s) ({runner.sharding}) in "
            f"{runner.compile_s:.1f} s"
        )
    bar = _progress(n, initial, progress)
    try:
        if client is None:
            written = _run_local(runner, store, samples, todo, fp, bar)
        else:
            written = _run_dask(config, store, samples, todo, cs, fp, bar, client, log)
    finally:
        bar.close()
    if len(done | written) < manifest["n_chunks"]:
        if max_chunks is not None:
            return None
        raise InvalidInput(
            f"{store.root}: chunks failed: rerun with resume=True (--resume) to retry only those"
        )
    df = store.write_table(config)
    if config.plots:
        from ._plots import plot_summaries

        plot_summaries(df, list(config.parameter_names), store.plots_dir / "summaries.png")
    log(f"sweep: {n} samples, {failures(df)} -> {store.table_path}")
    return df


def failures(df) -> str:
    """`"3 failed (2 diverged, 1 invalid_parameter)"`: the failed samples of a result
    table and why."""
    failed = df["status"] != 0
    counts = df.loc[failed, "status_name"].astype(str).value_counts()
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    why = ", ".join(f"{v} {k}" for k, v in ranked)
    return f"{int(failed.sum())} failed" + (f" ({why})" if why else "")


def _run_local(runner, store, samples, todo, fp, bar) -> set[int]:
    """Compute the chunks `todo`, each written and its checksum recorded as it
    comes in; returns the chunks written."""
    written: set[int] = set()
    if not todo:
        return written
    cs = runner.chunk_size
    failed = 0

    def finish(pending):
        nonlocal failed
        chunk, index, job = pending
        res = runner.collect(job)
        store.record_chunks({chunk: store.write_chunk(chunk, fp, index, res)})
        written.add(chunk)
        failed += int(np.sum(res["status"] != 0))
        bar.update(index.size)
        bar.set_postfix(failed=failed, refresh=False)

    pending = None
    for chunk in todo:
        index = _chunk_indices(chunk, cs, samples.shape[0])
        job = runner.dispatch(samples[index])  # runs while the last one is written
        if pending is not None:
            finish(pending)
        pending = (chunk, index, job)
    finish(pending)
    return written


def dask_chunk_task(
    root: str, config: dict, fingerprint: str, chunk_size: int, chunk: int, index, params
):
    """One Dask task: compute chunk `chunk` and write its file under `root`
    (skipped when it exists and passes the store's check). Returns a small dict of
    figures, with the file's `sha256` for the client to record."""
    store = SweepStore(root)
    n = int(np.size(index))
    if store.chunk_path(chunk).exists():
        try:
            digest, _, res = store.load_chunk(chunk)
        except ValueError:
            pass  # damaged or another sweep's: computed again below
        else:
            failed = int(np.sum(res["status"] != 0))
            return {"chunk": chunk, "n": n, "failed": failed, "skipped": True, "sha256": digest}
    cfg = SweepConfig.from_dict(config, source=f"{root}/manifest.json")
    if cfg.fingerprint() != fingerprint:
        raise RuntimeError(
            f"worker {socket.gethostname()}:{os.getpid()} reads the sweep config "
            "differently from the client: install the same jslew version everywhere"
        )
    runner = chunk_runner(cfg, chunk_size)
    t0 = time.perf_counter()
    res = runner(params)
    digest = store.write_chunk(chunk, fingerprint, index, res)
    return {
        "sha256": digest,
        "chunk": chunk,
        "n": n,
        "failed": int(np.sum(res["status"] != 0)),
        "skipped": False,
        "seconds": time.perf_counter() - t0,
        "compile_s": runner.compile_s,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }


def _run_dask(config, store, samples, todo, cs, fp, bar, client, log) -> set[int]:
    """Send the chunks `todo` to `client` as tasks; record each checksum as its task
    comes back; returns the chunks written."""
    from distributed import as_completed

    written: set[int] = set()
    if not todo:
        return written
    cfg = config.to_dict()
    n = samples.shape[0]
    # Keys name the sweep and its folder: the same config sent twice to one
    # cluster for two folders must not share results.
    tag = hashlib.sha256(f"{fp}:{store.root}".encode()).hexdigest()[:16]
    futures = []
    for chunk in todo:
        index = _chunk_indices(chunk, cs, n)
        futures.append(
            client.submit(
                dask_chunk_task,
                str(store.root),
                cfg,
                fp,
                cs,
                chunk,
                index,
                samples[index],
                key=f"jslew-sweep-{tag}-chunk-{chunk:06d}",
                retries=config.retries,
            )
        )
    log(f"sweep: {len(futures)} chunk tasks sent to {client.scheduler.address}")
    failed, errors = 0, []
    for fut in as_completed(futures):
        try:
            info = fut.result()
        except Exception as e:  # a task that failed after its retries
            errors.append(f"{fut.key}: {type(e).__name__}: {e}")
            continue
        store.record_chunks({info["chunk"]: info["sha256"]})
        written.add(info["chunk"])
        failed += info["failed"]
        bar.update(info["n"])
        bar.set_postfix(failed=failed, refresh=False)
    for line in errors:
        log(f"sweep: task failed: {line}")
    return written
