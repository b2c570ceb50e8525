"""Issue 33 items 3, 9, 12 and the sweep parts of 13: a resumed sweep trusts nothing
altered (its sample table and config are checksummed in the manifest), a swept
parameter that cannot act is refused, the Dask connection has a timeout, and the
remaining tracebacks of `jslew sweep` are one line.

Sweeps here are `tests/test_sweep.py`'s tiny one (its config, so the compiled chunk
program is shared within a process); most refusals come before any compilation.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import socket
import threading
import time
import tracemalloc

import numpy as np
import pytest

import jslew
from jslew.cli._main import main
from jslew.sweeps._distributions import Uniform
from jslew.sweeps._run import run_sweep, sweep_bytes
from jslew.sweeps._scheduler import open_client, probe_scheduler
from jslew.sweeps._store import SweepStore
from jslew.sweeps._summaries import check_parameters_act, grid_size
from tests.test_sweep import ROOT, TINY, assert_same_table, tiny_config


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """The tiny sweep, its design drawn by `[sampling]` (2 chunks of 4), finished;
    and its config file."""
    base = tmp_path_factory.mktemp("finished")
    cfg = base / "tiny.toml"
    cfg.write_text(TINY)
    df = run_sweep(tiny_config(), base / "sweep", progress=False)
    return base / "sweep", cfg, df


def _copy(finished, tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(finished[0], out)
    return out


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def _files(folder) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# -- item 3: the sample table and the config --------------------------------------


def test_resume_refuses_an_altered_sample_table(finished, tmp_path, capsys):
    """The reproduction: with samples.npy edited (C1 set to 99) and one chunk deleted,
    `--resume` exited 0 and every row said C1 = 99, although the other chunk was
    computed with C1 in [2, 3.5]. Now it is refused, one line naming the file, and the
    folder is left as it was; with the table restored the resume finishes the sweep
    as first computed."""
    _, cfg, ref = finished
    out = _copy(finished, tmp_path)
    store = SweepStore(out)
    original = store.samples_path.read_bytes()
    edited = np.load(store.samples_path)
    assert 2.0 <= edited[:, 0].min() and edited[:, 0].max() <= 3.5
    edited[:, 0] = 99.0
    np.save(store.samples_path, edited)
    store.chunk_path(1).unlink()
    before = _files(out)
    argv = ["sweep", str(cfg), "--out", str(out), "--resume", "--no-progress"]
    assert main(argv) == 2
    line = _error_line(capsys)
    assert line.startswith(
        f"jslew sweep: error: {store.samples_path}: differs from the sample table the "
        "sweep was started with (fails its sha256 in the manifest"
    )
    assert _files(out) == before  # nothing computed, nothing of the user's replaced
    with pytest.raises(jslew.InvalidInput, match="samples.npy: differs from the sample table"):
        run_sweep(None, out, resume=True, progress=False)
    store.samples_path.write_bytes(original)
    assert main(argv) == 0
    assert_same_table(jslew.read_sweep(out), ref)
    manifest = json.loads(store.manifest_path.read_text())
    assert manifest["samples_sha256"] == hashlib.sha256(original).hexdigest()


def test_resume_refuses_a_changed_config(finished, tmp_path, capsys):
    """The config's checksum is the fingerprint of the parsed, normalised config (every
    section but [run]): a changed value is refused naming the file, the key and both
    values; a comment, another key order or a [run] setting resumes. A manifest whose
    own config no longer reproduces its fingerprint is refused naming the field."""
    out = _copy(finished, tmp_path)
    changed = tmp_path / "changed.toml"
    changed.write_text(TINY.replace("rtol = 1e-6", "rtol = 1e-7"))
    argv = ["sweep", str(changed), "--out", str(out), "--resume", "--no-progress"]
    assert main(argv) == 2
    assert _error_line(capsys) == (
        f"jslew sweep: error: {changed}: differs from the config {out} was started with "
        "(key 'simulation.rtol' differs: 1e-06 there, 1e-07 here); a resumed sweep must "
        "keep every section but [run]"
    )
    same = tmp_path / "same.toml"
    same.write_text(
        "# the same sweep, written otherwise\n"
        + TINY.replace("rtol = 1e-6\n    atol = 1e-8", "atol = 1e-8\n    rtol = 1e-6").replace(
            "plots = true", "plots = false"
        )
    )
    assert main(["sweep", str(same), "--out", str(out), "--resume", "--no-progress"]) == 0
    capsys.readouterr()
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"]["parameters"]["C1"]["high"] = 99.0
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(jslew.InvalidInput) as info:
        run_sweep(None, out, resume=True, progress=False)
    assert str(info.value).startswith(
        f"{out / 'manifest.json'}: field 'config' does not match the manifest's fingerprint"
    )


def test_previous_version_manifest_resumes_or_is_refused(finished, tmp_path):
    """A manifest of version 1 (no checksum of samples.npy) resumes when samples.npy is
    the design [sampling] draws, and is upgraded; with any other table (a design of
    one's own, or an edit) it is refused in one line and left as it was."""
    _, _, ref = finished
    out = _copy(finished, tmp_path)
    store = SweepStore(out)
    manifest = json.loads(store.manifest_path.read_text())
    del manifest["samples_sha256"]
    manifest["version"] = 1
    legacy = json.dumps(manifest)
    store.manifest_path.write_text(legacy)
    store.chunk_path(1).unlink()
    logged = []
    df = run_sweep(None, out, resume=True, progress=False, log=logged.append)
    assert_same_table(df, ref)
    assert any("upgraded from version 1" in line for line in logged), logged
    upgraded = json.loads(store.manifest_path.read_text())
    assert upgraded["version"] == 2
    assert upgraded["samples_sha256"] == hashlib.sha256(store.samples_path.read_bytes()).hexdigest()

    own = tmp_path / "own"
    shutil.copytree(finished[0], own)
    (own / "manifest.json").write_text(legacy)
    samples = np.load(own / "samples.npy")
    samples[0, 0] = 3.0  # within the distribution: only the design tells it apart
    np.save(own / "samples.npy", samples)
    with pytest.raises(jslew.InvalidInput) as info:
        run_sweep(None, own, resume=True, progress=False)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(
        f"{own / 'samples.npy'}: cannot be checked: the manifest (version 1, an earlier "
        "jslew) has no checksum of it, and it is not the design [sampling] draws"
    )
    assert (own / "manifest.json").read_text() == legacy


# -- item 9: a swept parameter that cannot act -------------------------------------


def test_vacuum_sweep_of_a_drag_parameter_is_refused(tmp_path, capsys):
    """The reproduction: a vacuum sweep of C1 gave results bit-identical to the air
    sweep (the drag law reads C1 whatever the atmosphere's name), labelled vacuum.
    It is refused before any work, naming the file, the key and the rule, which lists
    what the vacuum preset's atmosphere holds."""
    path = tmp_path / "vacuum.toml"
    path.write_text(TINY.replace('atmosphere = "air"', 'atmosphere = "vacuum"'))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    assert _error_line(capsys).startswith(
        f"jslew sweep: error: {path}: key 'parameters.C1': cannot be swept in vacuum: "
        "atmosphere = 'vacuum' is no air (its rho_a = 0, C1 = 0, C2 = 0"
    )
    assert not out.exists()
    with pytest.raises(jslew.InvalidInput, match=r"key 'fixed.C1': = 2.78 in vacuum"):
        check_parameters_act(
            tiny_config(atmosphere="vacuum", parameters={"k_p": Uniform(-45.0, -42.0)}).replace(
                fixed={"C1": 2.78}
            )
        )


@pytest.mark.parametrize(
    "changes, inert",
    [
        (dict(parameters={"rho_a": Uniform(1.0, 1.3), "k_p": Uniform(-45.0, -42.0)}), "rho_a"),
        (
            dict(
                atmosphere="vacuum",
                effects={"added_mass": {}},
                parameters={"mu_a": Uniform(0.0, 0.5)},
            ),
            "mu_a",
        ),
        (dict(effects={"added_mass": {}}, parameters={"mu_a": Uniform(0.0, 0.5)}), None),
        (
            dict(
                atmosphere="vacuum",
                effects={"backlash": {"1/k_g": 1e-4}},
                parameters={"b": Uniform(0.0, 2e-3), "C_v": Uniform(1e-5, 1e-3)},
            ),
            None,
        ),
    ],
    ids=["rho_a in air", "mu_a in vacuum", "mu_a in air", "backlash gap in vacuum"],
)
def test_a_parameter_nothing_depends_on_is_refused(changes, inert):
    """The rule is the model's: a parameter by which the vector field, the channels
    and the initial state have zero derivative cannot act (rho_a, read by nothing;
    added_mass in vacuum), while the same effect in air, or a backlash gap, is swept."""
    cfg = tiny_config(**changes)
    if inert is None:
        check_parameters_act(cfg)
        return
    with pytest.raises(jslew.InvalidInput) as info:
        check_parameters_act(cfg)
    assert str(info.value) == (
        f"tiny.toml: key 'parameters.{inert}': has no effect in this model (atmosphere = "
        f"{cfg.atmosphere!r}, effects: {', '.join(cfg.effects) or 'none'}): the equations of "
        "motion, the recorded channels and the initial state do not depend on it, so every "
        "sample would give the same results; leave it out of [parameters]"
    )


def test_example_sweeps_sweep_parameters_that_act():
    folder = os.path.join(ROOT, "examples", "sweeps")
    for name in sorted(f for f in os.listdir(folder) if f.endswith(".toml")):
        check_parameters_act(jslew.SweepConfig.from_toml(os.path.join(folder, name)))


# -- item 12: a service that is not a Dask scheduler -------------------------------


class _NotAScheduler:
    """A TCP server on 127.0.0.1 that accepts, sends `answer` (nothing: silent) and
    holds every connection until `stop()`, at the latest `lifetime` seconds after it
    started (so a client that waits on it for ever is ended, and the test with it)."""

    def __init__(self, answer: bytes, lifetime: float = 30.0):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.answer, self.deadline = answer, time.monotonic() + lifetime
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        held = []
        while not self.done.is_set() and time.monotonic() < self.deadline:
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            if self.answer:
                conn.sendall(self.answer)
            held.append(conn)
        for conn in held:
            conn.close()
        self.sock.close()

    def stop(self):
        self.done.set()
        self.thread.join(5)


@pytest.mark.parametrize(
    "answer, why",
    [
        (b"", r"no Dask scheduler answered at '{address}' within 2 s"),
        (b"HTTP/1.0 400 Bad Request\r\n\r\n", r"'{address}' is not a Dask scheduler"),
    ],
    ids=["silent", "garbage"],
)
def test_scheduler_that_is_not_dask_is_refused_in_time(tmp_path, capsys, answer, why):
    """The reproduction: `--scheduler tcp://127.0.0.1:PORT` at a service that is not a
    Dask scheduler printed nothing and never returned (distributed awaits the
    handshake without a limit). Now one line naming the address, within the
    timeout, and no output folder."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "out"
    server = _NotAScheduler(answer)
    address = f"tcp://127.0.0.1:{server.port}"
    try:
        t0 = time.monotonic()
        argv = ["sweep", str(cfg), "--out", str(out), "--no-progress"]
        rc = main([*argv, "--scheduler", address, "--scheduler-timeout", "2"])
        elapsed = time.monotonic() - t0
    finally:
        server.stop()
    line = _error_line(capsys)
    assert rc == 2 and elapsed < 20, (rc, elapsed, line)
    assert line.startswith("jslew sweep: error: " + why.format(address=address))
    assert not out.exists()


def test_a_real_scheduler_passes_the_probe():
    """The probe is no obstacle to a Dask scheduler: it answers as one, and the client
    opens (a local scheduler with no workers)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=0, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        assert probe_scheduler(cluster.scheduler_address, 10)["type"] == "Scheduler"
        client, own = open_client(cluster.scheduler_address, 10)
        try:
            assert own and client.scheduler.address == cluster.scheduler_address
        finally:
            client.close()


# -- item 13: one line, not a traceback ---------------------------------------------


@pytest.mark.parametrize(
    "scheduler, line",
    [
        ("{bad_json}", "{bad_json}: not a Dask scheduler file (invalid JSON: "),
        ("{no_address}", "{no_address}: field 'address' is missing: a Dask scheduler file"),
        ("{http_file}", "{http_file}: field 'address' = 'http://127.0.0.1:8786': scheme 'http'"),
        ("http://127.0.0.1:8786", "--scheduler = 'http://127.0.0.1:8786': scheme 'http' is not"),
        ("", "--scheduler = '': must be a Dask scheduler address tcp://HOST:PORT or a"),
        ("tcp://127.0.0.1", "--scheduler = 'tcp://127.0.0.1': missing port number"),
    ],
    ids=["invalid JSON", "no address", "http in the file", "http", "empty", "no port"],
)
def test_bad_scheduler_is_one_line(tmp_path, capsys, scheduler, line):
    files = {
        "bad_json": (tmp_path / "bad.json", "{not json"),
        "no_address": (tmp_path / "none.json", '{"type": "Scheduler"}'),
        "http_file": (tmp_path / "http.json", '{"address": "http://127.0.0.1:8786"}'),
    }
    for path, text in files.values():
        path.write_text(text)
    paths = {k: str(p) for k, (p, _) in files.items()}
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "out"
    argv = ["sweep", str(cfg), "--out", str(out), "--no-progress"]
    assert main([*argv, "--scheduler", scheduler.format(**paths)]) == 2
    assert _error_line(capsys).startswith("jslew sweep: error: " + line.format(**paths))
    assert not out.exists()


def test_memory_estimate_of_a_huge_grid_allocates_nothing(tmp_path, capsys):
    """The reproduction: `rate = 1e9` (20 s) made the memory estimate itself allocate
    the 160 GB grid (a MemoryError traceback). The estimate is from counts; the
    refusal is one line naming the keys to lower."""
    cfg = tiny_config(t_end=20.0, rate=1e9)
    assert grid_size(cfg) == 20_000_000_001
    tracemalloc.start()
    try:
        estimate = sweep_bytes(cfg, 4)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert estimate > 8 * 20_000_000_001 and peak < 50e6
    path = tmp_path / "huge.toml"
    huge = TINY.replace("t_end = 3.0", "t_end = 20.0").replace("rate = 10.0", "rate = 1e9")
    path.write_text(huge)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    line = _error_line(capsys)
    assert line.startswith(f"jslew sweep: error: {path}: the sweep of 6 samples needs about ")
    assert "[simulation] rate x t_end (2e+10 grid points a sample)" in line
    assert not out.exists()
