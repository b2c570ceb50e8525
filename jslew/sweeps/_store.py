"""A sweep's directory: nothing finished is ever lost, nothing half-written is
ever read.

```
OUT/
  manifest.json          the config, its fingerprint, the chunking, the sha256 of
                         samples.npy (written after it), each finished chunk's sha256
                         (added as chunks come in)
  samples.npy            every sample, (n_samples, P), drawn once
  chunks/chunk-000012.npz  one per finished chunk
  sweep.parquet          the result table, written when every chunk is in
  traces.parquet         decimated traces (long format), when asked for
  plots/summaries.png    summaries against parameters
```

Every file is written to a temporary name in its own folder and renamed into
place (`os.replace`, atomic on POSIX and Windows), so a chunk file that exists is
complete; a sweep killed mid-write leaves only a hidden temporary file, which
nothing reads. A chunk file is the whole record of its chunk, so workers on other
machines that share the folder need no coordination. The process that runs the
sweep records each chunk's sha256 in the manifest (`chunk_sha256`) as the chunk
comes in; a chunk is finished when its file matches that checksum. On resume a
chunk file that fails it (damaged, truncated, altered) is reported by name and
recomputed; one with no checksum yet (the run stopped between the chunk and the
manifest) is kept if it reads back whole as a chunk of this sweep. The folder
may hold other files: a sweep writes only `SWEEP_FILES` there.

**What a resume trusts.** Nothing it can check: the chunks computed so far were
computed from one sample table and one config, so a resume whose `samples.npy` or
config differs from the manifest's is refused, naming the file (and, for a config,
the first key that differs), rather than finish a table whose rows mix two sweeps.

- The sample table: `samples_sha256`, the sha256 of `samples.npy`'s bytes (the
  file as written: any edit, header or values, changes it). Every read of the
  table (`samples`) checks it.
- The config: `fingerprint`, the sha256 of the *parsed, normalised* config's result
  sections (`SweepConfig.fingerprint`: every section but `[run]`, defaults filled
  in, `batching = "auto"` resolved), not of the TOML's bytes, so that a comment,
  the order of keys, a `[run]` setting (how to compute, not what) or a config given
  as a dict resumes, while any change to what is computed is refused. The manifest's
  own copy of the config (`config`) must reproduce it (`check_config`).

A manifest of the previous version (`version` 1: no `samples_sha256`) is upgraded
on resume when its `samples.npy` is exactly the design its `[sampling]` draws
(method and seed are deterministic): that is the table the chunks were computed
from. Otherwise (a design of one's own, `run_sweep(samples=...)`, or an edited
file) nothing can tell the table apart from the one the chunks saw, and the resume
is refused in one line (`upgrade_legacy`).
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._exceptions import InvalidInput
from ..io._atomic import atomic_path, write_bytes
from ..solve._status import STATUS
from ._config import SweepConfig
from ._summaries import FLAGS, SUMMARIES, SUMMARY_UNITS, sensitivity_key, trace_times

FORMAT = "jslew-sweep"
FORMAT_VERSION = 2
#: Earlier versions a resume accepts (and upgrades: `SweepStore.upgrade_legacy`).
LEGACY_VERSIONS = (1,)
_CHUNK = re.compile(r"^chunk-(\d{6,})\.npz$")


#: The files and folders a sweep writes into its output folder, and nothing else.
SWEEP_FILES = (
    "manifest.json",
    "samples.npy",
    "chunks/",
    "sweep.parquet",
    "traces.parquet",
    "plots/",
    "plots/summaries.png",
)

#: What `np.load` of a damaged npz file may raise.
_UNREADABLE = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile)


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class SweepStore:
    """The files of one sweep in `root`."""

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()
        self._manifest: dict | None = None

    # -- paths ------------------------------------------------------------------

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    @property
    def samples_path(self) -> Path:
        return self.root / "samples.npy"

    @property
    def table_path(self) -> Path:
        return self.root / "sweep.parquet"

    @property
    def traces_path(self) -> Path:
        return self.root / "traces.parquet"

    @property
    def plots_dir(self) -> Path:
        return self.root / "plots"

    def chunk_path(self, chunk: int) -> Path:
        return self.root / "chunks" / f"chunk-{chunk:06d}.npz"

    # -- manifest and samples ---------------------------------------------------

    def exists(self) -> bool:
        return self.manifest_path.exists()

    def create(self, config: SweepConfig, samples: np.ndarray, chunk_size: int):
        """Start a sweep: samples first, the manifest last (its presence says the
        sweep exists and its samples are complete)."""
        n = samples.shape[0]
        buf = io.BytesIO()
        np.save(buf, samples)
        write_bytes(self.samples_path, buf.getvalue())
        manifest = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fingerprint": config.fingerprint(),
            "samples_sha256": sha256(buf.getvalue()),
            "n_samples": int(n),
            "chunk_size": int(chunk_size),
            "n_chunks": int(-(-n // chunk_size)),
            "parameters": list(config.parameter_names),
            "summaries": list(SUMMARIES),
            "config": config.to_dict(),
            "config_toml": config.to_toml(),
            "chunk_sha256": {},
        }
        self._write_manifest(manifest)
        return manifest

    def _write_manifest(self, manifest: dict) -> None:
        write_bytes(self.manifest_path, json.dumps(manifest, indent=1).encode() + b"\n")
        self._manifest = manifest

    def manifest(self) -> dict:
        if self._manifest is not None:
            return self._manifest
        try:
            m = json.loads(self.manifest_path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InvalidInput(f"{self.manifest_path}: not a readable manifest ({e})") from None
        versions = (FORMAT_VERSION, *LEGACY_VERSIONS)
        if not isinstance(m, dict) or m.get("format") != FORMAT or m.get("version") not in versions:
            raise InvalidInput(
                f"{self.manifest_path}: not a {FORMAT} manifest of version "
                f"{' or '.join(map(str, versions))}"
            )
        sums = m.setdefault("chunk_sha256", {})
        if not isinstance(sums, dict):
            raise InvalidInput(f"{self.manifest_path}: chunk_sha256 must map chunk to checksum")
        if m["version"] == FORMAT_VERSION and not isinstance(m.get("samples_sha256"), str):
            raise InvalidInput(
                f"{self.manifest_path}: field 'samples_sha256' must be the sha256 of "
                "samples.npy (a version 2 manifest always has it)"
            )
        self._manifest = m
        return m

    @property
    def legacy(self) -> bool:
        """Whether the manifest is of an earlier version (no `samples_sha256`)."""
        return self.manifest()["version"] != FORMAT_VERSION

    def check_config(self) -> None:
        """Refuse a manifest whose config (`config`) does not reproduce its own
        `fingerprint`: edited by hand, or read differently by this jslew."""
        m = self.manifest()
        config = self.config()
        if config.fingerprint() != m.get("fingerprint"):
            raise InvalidInput(
                f"{self.manifest_path}: field 'config' does not match the manifest's "
                "fingerprint (edited, or written by a jslew that reads configs "
                "differently): the chunks cannot be trusted to be of this config"
            )

    def upgrade_legacy(self, config: SweepConfig, log: Callable[[str], None]) -> None:
        """Give an earlier version's manifest the sha256 of `samples.npy`, if that file
        is exactly the design `config`'s `[sampling]` draws; else refuse (see the
        module docstring)."""
        from ._distributions import draw_samples

        m = self.manifest()
        data = self._samples_bytes()
        samples = self._parse_samples(data)
        drawn = draw_samples(
            config.parameters, config.n_samples, method=config.method, seed=config.seed
        )
        if samples.shape != drawn.shape or not np.array_equal(samples, drawn):
            raise InvalidInput(
                f"{self.samples_path}: cannot be checked: the manifest (version "
                f"{m['version']}, an earlier jslew) has no checksum of it, and it is not "
                "the design [sampling] draws (a design of your own, or edited); restore "
                "the table the sweep was started with, or start again in another folder"
            )
        upgraded = {**m, "version": FORMAT_VERSION, "samples_sha256": sha256(data)}
        self._write_manifest(upgraded)
        log(
            f"sweep: {self.manifest_path}: upgraded from version {m['version']} (samples.npy "
            "is the design [sampling] draws; its sha256 is now recorded)"
        )

    def record_chunks(self, sums: dict[int, str]) -> None:
        """Record finished chunks' sha256 in the manifest (rewritten atomically)."""
        if not sums:
            return
        m = dict(self.manifest())
        m["chunk_sha256"] = {**m["chunk_sha256"], **{str(c): h for c, h in sums.items()}}
        self._write_manifest(m)

    def config(self) -> SweepConfig:
        return SweepConfig.from_dict(self.manifest()["config"], source=str(self.manifest_path))

    def _samples_bytes(self) -> bytes:
        try:
            return self.samples_path.read_bytes()
        except OSError as e:
            raise InvalidInput(f"{self.samples_path}: cannot be read ({e.strerror or e})") from None

    def _parse_samples(self, data: bytes) -> np.ndarray:
        m = self.manifest()
        try:
            samples = np.load(io.BytesIO(data), allow_pickle=False)
        except _UNREADABLE as e:
            raise InvalidInput(
                f"{self.samples_path}: not a readable samples file ({type(e).__name__}: {e})"
            ) from None
        want = (m["n_samples"], len(m["parameters"]))
        if samples.shape != want or samples.dtype != np.float64:
            raise InvalidInput(
                f"{self.samples_path}: holds {samples.dtype} {samples.shape}: must be "
                f"float64 {want} (n_samples, parameters)"
            )
        return samples

    def samples(self) -> np.ndarray:
        """The sample table, checked against the manifest's `samples_sha256`: the
        table every chunk was computed from, or `InvalidInput` naming the file."""
        data = self._samples_bytes()
        m = self.manifest()
        if self.legacy:
            raise InvalidInput(
                f"{self.manifest_path}: version {m['version']} (an earlier jslew) has no "
                "checksum of samples.npy; resume the sweep to check and upgrade it"
            )
        if sha256(data) != m["samples_sha256"]:
            raise InvalidInput(
                f"{self.samples_path}: differs from the sample table the sweep was started "
                "with (fails its sha256 in the manifest: edited or replaced); its finished "
                "chunks were computed from that table: restore it, or start again in "
                "another folder"
            )
        return self._parse_samples(data)

    # -- chunks -----------------------------------------------------------------

    def finished(self) -> set[int]:
        d = self.root / "chunks"
        if not d.is_dir():
            return set()
        return {int(m.group(1)) for p in d.iterdir() if (m := _CHUNK.match(p.name))}

    def chunk_bytes(self, fingerprint: str, index, results: dict) -> bytes:
        """One chunk's file contents (results already stripped of padding)."""
        arrays = {f"r_{k}": np.asarray(v) for k, v in results.items()}
        buf = io.BytesIO()
        np.savez(buf, index=np.asarray(index), fingerprint=np.asarray(fingerprint), **arrays)
        return buf.getvalue()

    def write_chunk(self, chunk: int, fingerprint: str, index, results: dict) -> str:
        """Persist one chunk's results; returns the file's sha256 (not recorded: the
        caller records it, with `record_chunks`, once the file is in place)."""
        data = self.chunk_bytes(fingerprint, index, results)
        write_bytes(self.chunk_path(chunk), data)
        return sha256(data)

    def _parse_chunk(self, chunk: int, data: bytes, fingerprint: str):
        """The chunk's `(index, results)` from its bytes; `ValueError` naming the
        file when they are not a whole chunk of this sweep."""
        path = self.chunk_path(chunk)
        try:
            with np.load(io.BytesIO(data)) as z:
                index = z["index"]
                results = {k[2:]: z[k] for k in z.files if k.startswith("r_")}
                fp = str(z["fingerprint"])
        except _UNREADABLE as e:
            raise InvalidInput(f"{path}: not a readable chunk ({type(e).__name__}: {e})") from None
        if fp != fingerprint:
            raise InvalidInput(f"{path}: belongs to another sweep")
        m = self.manifest()
        want = np.arange(
            chunk * m["chunk_size"], min((chunk + 1) * m["chunk_size"], m["n_samples"])
        )
        if not np.array_equal(index, want) or "status" not in results:
            raise InvalidInput(f"{path}: does not hold chunk {chunk}'s samples")
        return index, results

    def load_chunk(self, chunk: int) -> tuple[str, np.ndarray, dict]:
        """`(sha256, index, results)` of a chunk file that is finished and intact;
        else `ValueError` naming the file and what is wrong (unreadable, fails its
        recorded checksum, not a whole chunk of this sweep)."""
        path = self.chunk_path(chunk)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise InvalidInput(f"{path}: cannot be read ({e.strerror or e})") from None
        digest = sha256(data)
        m = self.manifest()
        want = m["chunk_sha256"].get(str(chunk))
        if want is not None and digest != want:
            raise InvalidInput(
                f"{path}: fails its sha256 checksum in the manifest (damaged or altered)"
            )
        return (digest, *self._parse_chunk(chunk, data, m["fingerprint"]))

    def verified(self, log: Callable[[str], None] = lambda msg: None) -> set[int]:
        """The finished chunks: files that read back whole, as chunks of this sweep,
        matching their recorded checksum. Each that fails is reported by name
        through `log` (and is to be recomputed); one that passes with no checksum
        recorded yet gets it recorded."""
        good, adopt = set(), {}
        m = self.manifest()
        sums = m["chunk_sha256"]
        for chunk in sorted(c for c in self.finished() if c < m["n_chunks"]):
            try:
                digest = self.load_chunk(chunk)[0]
            except ValueError as e:
                log(f"sweep: {e}; recomputing it")
                continue
            good.add(chunk)
            if str(chunk) not in sums:
                adopt[chunk] = digest
        self.record_chunks(adopt)
        return good

    def read_chunk(self, chunk: int) -> tuple[np.ndarray, dict]:
        """A finished chunk's `(index, results)`, checked as `verified` does; its
        checksum must be recorded."""
        if str(chunk) not in self.manifest()["chunk_sha256"]:
            raise InvalidInput(
                f"{self.chunk_path(chunk)}: no checksum in the manifest; resume the sweep"
            )
        _, index, results = self.load_chunk(chunk)
        return index, results

    # -- the result table -------------------------------------------------------

    def gather(self) -> dict[str, np.ndarray]:
        """Every chunk's results, in sample order."""
        m = self.manifest()
        missing = sorted(set(range(m["n_chunks"])) - self.finished())
        if missing:
            raise InvalidInput(
                f"{self.root}: {len(missing)} of {m['n_chunks']} chunks unfinished "
                f"(first: {missing[0]}); resume the sweep"
            )
        parts = [self.read_chunk(c) for c in range(m["n_chunks"])]
        index = np.concatenate([p[0] for p in parts])
        if not np.array_equal(index, np.arange(m["n_samples"])):
            raise InvalidInput(f"{self.root}: chunks do not cover the samples exactly once")
        keys = parts[0][1].keys()
        return {k: np.concatenate([p[1][k] for p in parts]) for k in keys}

    def write_table(self, config: SweepConfig):
        """`sweep.parquet` (and `traces.parquet`): one row per sample."""
        import pandas as pd

        m = self.manifest()
        res = self.gather()
        samples = self.samples()
        names = m["parameters"]
        cols: dict[str, np.ndarray] = {"sample": np.arange(m["n_samples"])}
        for j, name in enumerate(names):
            cols[name] = samples[:, j]
        for k in SUMMARIES:
            cols[k] = res[k]
        for k in FLAGS:
            cols[k] = res[k]
        cols["status_name"] = np.asarray(STATUS, dtype=object)[res["status"]]
        for k in SUMMARIES:
            if sensitivity_key(k) in res:
                for j, name in enumerate(names):
                    cols[sensitivity_column(k, name)] = res[sensitivity_key(k)][:, j]
        df = pd.DataFrame(cols)
        df["status_name"] = pd.Categorical(df["status_name"], categories=STATUS)
        df.attrs["jslew"] = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fingerprint": m["fingerprint"],
            "config": m["config"],
            "config_toml": m["config_toml"],
            "parameters": names,
            "summaries": list(SUMMARIES),
            "units": SUMMARY_UNITS,
            "status_names": list(STATUS),
        }
        with atomic_path(self.table_path) as tmp:
            df.to_parquet(tmp, index=False)
        if "traces" in res:
            tr = res["traces"]  # (N, channels, T')
            t = trace_times(config)
            n, _, nt = tr.shape
            long = {"sample": np.repeat(np.arange(n), nt), "t": np.tile(t, n)}
            for c, name in enumerate(config.trace_channels):
                long[name] = tr[:, c, :].reshape(-1)
            tdf = pd.DataFrame(long)
            tdf.attrs["jslew"] = {"fingerprint": m["fingerprint"], "units": "s, V"}
            with atomic_path(self.traces_path) as tmp:
                tdf.to_parquet(tmp, index=False)
        return df


def sensitivity_column(summary: str, parameter: str) -> str:
    """The table column of $\\partial\\,\\text{summary}/\\partial\\,\\text{parameter}$."""
    return f"d({summary})/d({parameter})"


def read_sweep(out_dir: str | Path):
    """The result table of the sweep in `out_dir` (`pandas.read_parquet` of its
    `sweep.parquet`; the config is in `.attrs["jslew"]["config"]`)."""
    import pandas as pd

    path = Path(out_dir) / "sweep.parquet"
    if not path.is_file():
        raise OSError(f"{path}: no sweep table (is the sweep finished?)")
    return pd.read_parquet(path)
