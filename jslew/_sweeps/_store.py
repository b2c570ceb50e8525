"""A sweep's directory: nothing finished is ever lost, nothing half-written is
ever read.

```
OUT/
  manifest.json          the config, its fingerprint, the chunking (written first)
  samples.npy            every sample, (n_samples, P), drawn once
  chunks/chunk-000012.npz  one per finished chunk (the only progress record)
  sweep.parquet          the result table, written when every chunk is in
  traces.parquet         decimated traces (long format), when asked for
  plots/summaries.png    summaries against parameters
```

Every file is written to a temporary name in its own folder and renamed into
place (`os.replace`, atomic on POSIX and Windows), so a chunk file that exists is
complete; a sweep killed mid-write leaves only a hidden `.tmp-*` file, which
nothing reads. A chunk file is the whole record of its chunk, so workers on other
machines that share the folder need no coordination: finished = the file exists.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path

import numpy as np

from .. import _solve
from .._atomic import atomic_path
from ._config import SweepConfig
from ._summaries import FLAGS, SUMMARIES, SUMMARY_UNITS, sensitivity_key, trace_times

FORMAT = "jslew-sweep"
FORMAT_VERSION = 1
_CHUNK = re.compile(r"^chunk-(\d{6,})\.npz$")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` whole or not at all, flushed to disk before the rename (a chunk
    file must survive the machine that wrote it)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


class SweepStore:
    """The files of one sweep in `root`."""

    def __init__(self, root: str | Path):
        self.root = Path(root).resolve()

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
        atomic_write_bytes(self.samples_path, buf.getvalue())
        manifest = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fingerprint": config.fingerprint(),
            "n_samples": int(n),
            "chunk_size": int(chunk_size),
            "n_chunks": int(-(-n // chunk_size)),
            "parameters": list(config.parameter_names),
            "summaries": list(SUMMARIES),
            "config": config.to_dict(),
            "config_toml": config.to_toml(),
        }
        atomic_write_bytes(self.manifest_path, json.dumps(manifest, indent=1).encode() + b"\n")
        return manifest

    def manifest(self) -> dict:
        try:
            m = json.loads(self.manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"{self.manifest_path}: not a readable manifest ({e})") from None
        if m.get("format") != FORMAT or m.get("version") != FORMAT_VERSION:
            raise ValueError(f"{self.manifest_path}: not a {FORMAT} v{FORMAT_VERSION} manifest")
        return m

    def config(self) -> SweepConfig:
        return SweepConfig.from_dict(self.manifest()["config"], source=str(self.manifest_path))

    def samples(self) -> np.ndarray:
        return np.load(self.samples_path)

    # -- chunks -----------------------------------------------------------------

    def finished(self) -> set[int]:
        d = self.root / "chunks"
        if not d.is_dir():
            return set()
        return {int(m.group(1)) for p in d.iterdir() if (m := _CHUNK.match(p.name))}

    def write_chunk(self, chunk: int, fingerprint: str, index, results: dict):
        """Persist one chunk's results (already stripped of padding)."""
        arrays = {f"r_{k}": np.asarray(v) for k, v in results.items()}
        buf = io.BytesIO()
        np.savez(buf, index=np.asarray(index), fingerprint=np.asarray(fingerprint), **arrays)
        atomic_write_bytes(self.chunk_path(chunk), buf.getvalue())

    def read_chunk(self, chunk: int) -> tuple[np.ndarray, dict]:
        with np.load(self.chunk_path(chunk)) as z:
            index = z["index"]
            results = {k[2:]: z[k] for k in z.files if k.startswith("r_")}
            fp = str(z["fingerprint"])
        if fp != self.manifest()["fingerprint"]:
            raise ValueError(f"{self.chunk_path(chunk)}: belongs to another sweep")
        return index, results

    # -- the result table -------------------------------------------------------

    def gather(self) -> dict[str, np.ndarray]:
        """Every chunk's results, in sample order."""
        m = self.manifest()
        missing = sorted(set(range(m["n_chunks"])) - self.finished())
        if missing:
            raise ValueError(
                f"{self.root}: {len(missing)} of {m['n_chunks']} chunks unfinished "
                f"(first: {missing[0]}); resume the sweep"
            )
        parts = [self.read_chunk(c) for c in range(m["n_chunks"])]
        index = np.concatenate([p[0] for p in parts])
        if not np.array_equal(index, np.arange(m["n_samples"])):
            raise ValueError(f"{self.root}: chunks do not cover the samples exactly once")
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
        cols["status_name"] = np.asarray(_solve.STATUS, dtype=object)[res["status"]]
        for k in SUMMARIES:
            if sensitivity_key(k) in res:
                for j, name in enumerate(names):
                    cols[sensitivity_column(k, name)] = res[sensitivity_key(k)][:, j]
        df = pd.DataFrame(cols)
        df["status_name"] = pd.Categorical(df["status_name"], categories=_solve.STATUS)
        df.attrs["jslew"] = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "fingerprint": m["fingerprint"],
            "config": m["config"],
            "config_toml": m["config_toml"],
            "parameters": names,
            "summaries": list(SUMMARIES),
            "units": SUMMARY_UNITS,
            "status_names": list(_solve.STATUS),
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
