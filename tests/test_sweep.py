"""Monte Carlo sweeps (issue 6): sampling, config errors, the local chunked run,
resume, failed samples, sharded == unsharded, Dask == local, sensitivities.

Every sweep here is tiny (3 s at 10 Hz, 2 modes, rtol 1e-6) and the local tests
share one compiled chunk program (`chunk_runner` caches it per process).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import jslew
from jslew.cli._main import main
from jslew.sweeps._config import SweepConfig, tomllib
from jslew.sweeps._distributions import (
    LogUniform,
    Normal,
    TruncatedNormal,
    Uniform,
    draw_samples,
    unit_design,
)
from jslew.sweeps._run import chunk_runner, failures, run_sweep
from jslew.sweeps._store import SweepStore, sensitivity_column
from jslew.sweeps._summaries import (
    SUMMARIES,
    build_model,
    first_mode,
    sensitivity_key,
    settling,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TINY = textwrap.dedent(
    """
    [model]
    atmosphere = "air"
    n_modes = 2

    [simulation]
    t_end = 3.0
    rate = 10.0
    rtol = 1e-6
    atol = 1e-8

    [sampling]
    n_samples = 6
    method = "latin_hypercube"
    seed = 3

    [parameters]
    C1 = { dist = "uniform", low = 2.0, high = 3.5 }
    k_p = { dist = "normal", mean = -43.48, std = 3.0 }

    [output]
    trace_channels = ["e_o1"]
    trace_every = 1

    [run]
    chunk_size = 4
    plots = true
    """
)
DIVERGING = 4  # this sample gets a positive-feedback angle gain: it diverges
INVALID = 1  # this one a negative C1: it breaks a physical rule
MAX_STEPS = jslew.STATUS.index("max_steps_reached")


def tiny_config(**changes) -> SweepConfig:
    cfg = SweepConfig.from_dict(tomllib.loads(TINY), source="tiny.toml")
    return cfg.replace(**changes) if changes else cfg


def tiny_samples() -> np.ndarray:
    cfg = tiny_config()
    s = draw_samples(cfg.parameters, cfg.n_samples, method=cfg.method, seed=cfg.seed)
    s[DIVERGING, 1] = 1e5
    s[INVALID, 0] = -1.0
    return s


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The reference: the tiny sweep run here, on one device (default batching:
    lockstep)."""
    out = tmp_path_factory.mktemp("local")
    df = run_sweep(tiny_config(), out, samples=tiny_samples(), progress=False)
    return out, df


@pytest.fixture(scope="module")
def local_vmap(tmp_path_factory):
    """The tiny sweep with `batching = "vmap"` (each sample its own steps)."""
    out = tmp_path_factory.mktemp("local-vmap")
    df = run_sweep(tiny_config(batching="vmap"), out, samples=tiny_samples(), progress=False)
    return out, df


def assert_same_table(a: pd.DataFrame, b: pd.DataFrame, rtol: float = 0.0):
    """Same columns; integers, flags and names exactly; floats to `rtol` (0: bit for
    bit)."""
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        if a[c].dtype.kind == "f":
            x, y = a[c].to_numpy(), b[c].to_numpy()
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=c)
            np.testing.assert_allclose(x, y, rtol=rtol, atol=0, err_msg=c)
        else:
            assert (a[c].astype(str) == b[c].astype(str)).all(), c


# -- sampling -----------------------------------------------------------------------


def test_designs_are_stratified_and_reproducible():
    u = unit_design(64, 3, "latin_hypercube", seed=1)
    for j in range(3):  # one point in each of the 64 strata of every axis
        assert sorted(np.floor(u[:, j] * 64).astype(int)) == list(range(64))
    s = unit_design(64, 3, "sobol", seed=1)
    np.testing.assert_array_equal(s, unit_design(64, 3, "sobol", seed=1))
    assert not np.array_equal(s, unit_design(64, 3, "sobol", seed=2))
    assert np.all((s > 0) & (s < 1)) and abs(s.mean() - 0.5) < 0.02


def test_distributions_map_the_unit_interval():
    dists = {
        "a": Uniform(2.0, 3.5),
        "b": LogUniform(1e-5, 1e-3),
        "c": Normal(1.0, 0.5),
        "d": TruncatedNormal(0.0, 1.0, -0.5, 2.0),
    }
    x = draw_samples(dists, 4096, method="sobol", seed=0)
    assert x.shape == (4096, 4)
    assert 2.0 <= x[:, 0].min() and x[:, 0].max() <= 3.5
    assert 1e-5 <= x[:, 1].min() and x[:, 1].max() <= 1e-3
    assert abs(np.median(np.log10(x[:, 1])) + 4) < 0.01  # log-uniform: median 1e-4
    assert abs(x[:, 2].mean() - 1.0) < 0.01 and abs(x[:, 2].std() - 0.5) < 0.01
    assert -0.5 <= x[:, 3].min() and x[:, 3].max() <= 2.0


# -- config errors name the key -----------------------------------------------------


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda d: d.update(simulaton={}), "'simulaton'"),
        (lambda d: d["simulation"].update(tend=3), "'simulation.tend'"),
        (lambda d: d["simulation"].update(rtol=-1.0), "'simulation.rtol'"),
        (lambda d: d["sampling"].pop("n_samples"), "'sampling.n_samples'"),
        (lambda d: d["sampling"].update(method="halton"), "'sampling.method'"),
        (lambda d: d["parameters"]["C1"].update(dist="gauss"), "'parameters.C1.dist'"),
        (lambda d: d["parameters"]["C1"].update(mean=1.0), "'parameters.C1.mean'"),
        (lambda d: d["parameters"]["C1"].update(high=1.0), "'parameters.C1.high'"),
        (
            lambda d: d["parameters"].update(C_v={"dist": "loguniform", "low": 0, "high": 1}),
            "'parameters.C_v.low'",
        ),
        (lambda d: d["parameters"].update(C_v={"dist": "uniform"}), "'parameters.C_v.low'"),
        (lambda d: d.update(fixed={"k_1": "six"}), "'fixed.k_1'"),
        (lambda d: d["output"].update(trace_every=0), "'output.trace_every'"),
        (lambda d: d["run"].update(sharding="gspmd"), "'run.sharding'"),
    ],
)
def test_bad_config_names_the_key(edit, key):
    d = tomllib.loads(TINY)
    edit(d)
    with pytest.raises(ValueError, match=f"tiny.toml: key {key}"):
        build_model(SweepConfig.from_dict(d, source="tiny.toml"))


@pytest.mark.parametrize(
    "edit, key",
    [
        (
            lambda d: d["parameters"].update(warp={"dist": "uniform", "low": 0, "high": 1}),
            "'parameters.warp'",
        ),
        (
            lambda d: d["parameters"].update(C_v={"dist": "uniform", "low": -1, "high": 1}),
            "'parameters.C_v.low'",
        ),
        (lambda d: d["model"].update(effects={"warp_drive": {}}), "'model.effects.warp_drive'"),
        (lambda d: d["model"].update(effects={"backlash": {"zz": 1.0}}), "'model.effects.backlash"),
        (lambda d: d["output"].update(trace_channels=["e_o9"]), "'output.trace_channels'"),
        (lambda d: d.update(fixed={"k_9": 1.0}), "'fixed.k_9'"),
    ],
)
def test_bad_model_names_the_key(edit, key):
    d = tomllib.loads(TINY)
    edit(d)
    with pytest.raises(ValueError, match=f"tiny.toml: key {key}"):
        build_model(SweepConfig.from_dict(d, source="tiny.toml"))


def test_distribution_leaving_the_physical_range_is_refused_or_truncated(tmp_path):
    """Issue 12 item 3: `C1 ~ N(2, 5^2)` simulated negative C1 as 'ok'. The config
    reader refuses a support outside the parameter's physical range (the model's own
    rule table), in one line naming the file, the key and the rule; `truncate = true`
    draws the distribution conditioned on the range instead."""
    path = tmp_path / "normal.toml"
    normal = 'C1 = { dist = "normal", mean = 2.0, std = 5.0 }'
    path.write_text(TINY.replace('C1 = { dist = "uniform", low = 2.0, high = 3.5 }', normal))
    with pytest.raises(ValueError) as info:
        SweepConfig.from_toml(path)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1
    assert msg.startswith(f"{path}: key 'parameters.C1': dist = 'normal' has support [-inf, inf]")
    assert "Atmosphere.C1 (must be >= 0)" in msg and "truncate = true" in msg
    path.write_text(path.read_text().replace("std = 5.0 }", "std = 5.0, truncate = true }"))
    cfg = SweepConfig.from_toml(path)
    c1 = draw_samples(cfg.parameters, 4096, method="sobol", seed=0)[:, 0]
    assert c1.min() >= 0.0
    # scipy's truncated normal on [0, inf): its mean and median.
    from scipy.stats import truncnorm

    law = truncnorm(-2.0 / 5.0, np.inf, loc=2.0, scale=5.0)
    assert abs(c1.mean() - law.mean()) < 0.01 * law.std()
    assert abs(np.median(c1) - law.median()) < 0.01 * law.std()
    assert SweepConfig.from_dict(tomllib.loads(cfg.to_toml())) == cfg
    # A finite end outside the range names that end.
    with pytest.raises(ValueError, match=r"key 'parameters.EI.low': .*Panel.EI \(must be > 0\)"):
        SweepConfig.from_dict({**tomllib.loads(TINY), "parameters": {"EI": Uniform(0.0, 20.0)}})


def test_cli_bad_config_exits_2_naming_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("rate = 10.0", "rate = -10.0"))
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "key 'simulation.rate'" in err and "must be > 0" in err
    broken = tmp_path / "broken.toml"
    broken.write_text("[model\n")
    assert main(["sweep", str(broken), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_config_round_trips_through_toml():
    cfg = tiny_config(effects={"gear_compliance": {"1/k_g": 1e-4}}, fixed={"k_3": 0.0})
    back = SweepConfig.from_dict(tomllib.loads(cfg.to_toml()))
    assert back == cfg and back.fingerprint() == cfg.fingerprint()
    assert tiny_config(plots=False).fingerprint() == tiny_config().fingerprint()
    assert tiny_config(rtol=1e-7).fingerprint() != tiny_config().fingerprint()


def test_example_configs_are_valid():
    folder = os.path.join(ROOT, "examples", "sweeps")
    names = sorted(f for f in os.listdir(folder) if f.endswith(".toml"))
    assert len(names) >= 2
    for name in names:
        build_model(SweepConfig.from_toml(os.path.join(folder, name)))


# -- summaries ---------------------------------------------------------------------


def test_settling_time_interpolates_the_last_crossing():
    ts = jnp.linspace(0.0, 4.0, 5)
    e = jnp.array([0.0, -1.0, 0.5, 0.03, 0.0])  # threshold 0.05: crossed in (2, 3)
    peak, t, settled = settling(ts, e)
    assert float(peak) == 1.0 and bool(settled)
    assert float(t) == pytest.approx(2.0 + (0.5 - 0.05) / (0.5 - 0.03))
    peak, t, settled = settling(ts, jnp.array([0.0, 1.0, 0.0, 0.0, 0.9]))
    assert not bool(settled) and float(t) == 4.0


def test_first_mode_host_eig_matches_native_with_derivatives():
    m = jslew.paper("vacuum", "torque_shaping", n_modes=2)

    def f(c_v, eig):
        return jnp.stack(first_mode(jslew.set_parameters(m, {"C_v": c_v}), eig))

    def value_and_slope(eig):
        jvp = jax.vmap(lambda c: jax.jvp(lambda c: f(c, eig), (c,), (jnp.ones_like(c),)))
        return jax.jit(jvp)(jnp.array([0.0, 2e-4]))

    native, host = value_and_slope("native"), value_and_slope("host")
    np.testing.assert_allclose(host[0], native[0], rtol=1e-10)
    np.testing.assert_allclose(host[1], native[1], rtol=1e-7)
    assert np.all(np.abs(native[1][:, 0]) > 1e3)  # C_v moves the first mode's damping
    table = jslew.modal_table(m).modes[0]
    assert float(native[0][0, 0]) == pytest.approx(table.damping_pct, rel=1e-10)
    assert float(native[0][0, 1]) == pytest.approx(table.frequency_hz, rel=1e-10)


# -- the local sweep ---------------------------------------------------------------


def test_local_sweep_table(local):
    out, df = local
    assert len(df) == 6 and list(df["sample"]) == list(range(6))
    np.testing.assert_array_equal(df[["C1", "k_p"]].to_numpy(), tiny_samples())
    # 2 chunks of 4: the last is padded with 2 rows that are never written.
    store = SweepStore(out)
    assert store.finished() == {0, 1}
    assert store.read_chunk(1)[0].tolist() == [4, 5]
    # The failed sample is recorded with its status, NaN summaries, not dropped.
    bad = df.loc[DIVERGING]
    assert bad["status"] == jslew.STATUS.index("diverged") and bad["status_name"] == "diverged"
    assert np.isnan(bad["peak_root_strain"]) and np.isnan(bad["drag_energy"])
    assert not bad["settled"]
    assert np.isfinite(bad["first_mode_damping_pct"])  # from the linear model
    # An invalid sample is failed with its reason, every summary NaN.
    invalid = df.loc[INVALID]
    assert invalid["status_name"] == "invalid_parameter" and not invalid["settled"]
    assert np.all(np.isnan(invalid[list(SUMMARIES)].to_numpy(float)))
    assert failures(df) == "2 failed (1 diverged, 1 invalid_parameter)"
    ok = df.drop(index=[DIVERGING, INVALID])
    assert (ok["status"] == 0).all() and (ok["status_name"] == "ok").all()
    assert np.all(np.isfinite(ok[list(SUMMARIES)].to_numpy()))
    assert (ok["drag_energy"] > 0).all() and (ok["settling_time"] <= 3.0).all()
    # Peak = max |e_o1| of the (undecimated) trace; first mode = modal_table.
    traces = pd.read_parquet(out / "traces.parquet")
    peaks = traces.groupby("sample")["e_o1"].apply(lambda e: e.abs().max())
    np.testing.assert_allclose(
        ok["peak_root_strain"], peaks.drop(index=[DIVERGING, INVALID]), rtol=0
    )
    m = jslew.set_parameters(jslew.paper("air", n_modes=2), {"C1": df.C1[0], "k_p": df.k_p[0]})
    assert df.first_mode_damping_pct[0] == pytest.approx(
        jslew.modal_table(m).modes[0].damping_pct, rel=1e-9
    )
    # One line for a pandas user; the config travels with the table.
    back = pd.read_parquet(out / "sweep.parquet")
    assert_same_table(back, df)
    cfg = SweepConfig.from_dict(back.attrs["jslew"]["config"])
    assert cfg == tiny_config()
    assert back.attrs["jslew"]["units"]["settling_time"] == "s"
    with open(out / "plots" / "summaries.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_resume_skips_finished_chunks(local, tmp_path):
    _, ref = local
    out = tmp_path / "sweep"
    cfg = tiny_config()
    assert run_sweep(cfg, out, samples=tiny_samples(), max_chunks=1, progress=False) is None
    store = SweepStore(out)
    assert store.finished() == {0} and not store.table_path.exists()
    # A write killed half-way leaves a temporary file: never read.
    (out / "chunks" / ".tmp-deadbeef.npz").write_bytes(b"half a chunk")
    before = os.stat(store.chunk_path(0))
    with pytest.raises(ValueError, match="holds a sweep already"):
        run_sweep(cfg, out, progress=False)
    with pytest.raises(ValueError, match="key 'simulation.rtol' differs"):
        run_sweep(cfg.replace(rtol=1e-7), out, resume=True, progress=False)
    df = run_sweep(cfg.replace(plots=False), out, resume=True, progress=False)
    after = os.stat(store.chunk_path(0))
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)
    assert_same_table(df, ref)


def test_sharded_equals_unsharded(local, local_vmap, tmp_path):
    """Two host devices (XLA flag, in a subprocess): with `vmap`, sample for sample
    equal; with the default lockstep, each device's half chunk takes its own steps, so
    equal to the tolerance, statuses exactly."""
    cfg_path = tmp_path / "tiny.toml"
    cfg_path.write_text(TINY)
    np.save(tmp_path / "samples.npy", tiny_samples())
    script = textwrap.dedent(
        f"""
        import jax, numpy as np
        from jslew.sweeps._run import run_sweep, chunk_runner
        from jslew.sweeps._config import SweepConfig
        assert jax.local_device_count() == 2, jax.devices()
        cfg = SweepConfig.from_toml({str(cfg_path)!r})
        for name, c in (("sharded", cfg), ("sharded-vmap", cfg.replace(batching="vmap"))):
            run_sweep(c, {str(tmp_path)!r} + "/" + name, progress=False,
                      samples=np.load({str(tmp_path / "samples.npy")!r}))
        print(chunk_runner(cfg, 4).sharding)
        """
    )
    env = dict(
        os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1] == "shard_map"
    # Same steps and statuses; floats to rounding: XLA's CPU kernels vectorise a
    # batch of 2 per device differently from a batch of 4 (seen: 5e-15 relative).
    vmapped = pd.read_parquet(tmp_path / "sharded-vmap" / "sweep.parquet")
    assert_same_table(vmapped, local_vmap[1], 1e-12)
    assert_agree(pd.read_parquet(tmp_path / "sharded" / "sweep.parquet"), local[1])


def test_dask_local_cluster_equals_local(local, tmp_path):
    """A real LocalCluster, two worker processes on loopback: the same table."""
    distributed = pytest.importorskip("distributed")
    _, ref = local
    with (
        distributed.LocalCluster(
            n_workers=2,
            processes=True,
            threads_per_worker=1,
            host="127.0.0.1",
            dashboard_address=None,
            worker_dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        df = run_sweep(
            tiny_config(plots=False),
            tmp_path / "dask",
            scheduler=client,
            samples=tiny_samples(),
            progress=False,
        )
        workers = client.run(os.getpid)
    assert len(workers) == 2
    assert_same_table(df, ref)


def test_sensitivities_match_finite_differences(local):
    cfg = tiny_config(sensitivities=True, chunk_size=2, trace_channels=())
    p0 = np.array([2.78, -43.48])
    res = chunk_runner(cfg, 2)(np.stack([p0, p0 + [0.3, 1.0]]))
    sens = np.stack([res[sensitivity_key(s)] for s in SUMMARIES], axis=1)
    assert sens.shape == (2, len(SUMMARIES), 2)
    h = np.array([1e-5 * 2.78, 1e-5 * 43.48])
    rows = np.stack([p0 + [h[0], 0], p0 - [h[0], 0], p0 + [0, h[1]], p0 - [0, h[1]]])
    plain = chunk_runner(tiny_config(), 4)(rows)  # the local fixture's program (lockstep)
    for i, s in enumerate(SUMMARIES):
        fd = [(plain[s][0] - plain[s][1]) / (2 * h[0]), (plain[s][2] - plain[s][3]) / (2 * h[1])]
        np.testing.assert_allclose(sens[0, i], fd, rtol=1e-4, atol=1e-9, err_msg=s)
    assert sensitivity_column("settling_time", "C1") == "d(settling_time)/d(C1)"


def test_cli_sweep_runs_stops_and_resumes(local, tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "cli"
    argv = ["sweep", str(cfg), "--out", str(out), "--no-progress"]
    assert main([*argv, "--max-chunks", "1"]) == 0
    assert "continue with --resume" in capsys.readouterr().out
    assert main(argv) == 2  # a sweep is there: resume it or choose another folder
    assert "--resume" in capsys.readouterr().err
    assert main([*argv, "--resume"]) == 0
    printed = capsys.readouterr()
    assert "6 samples, 0 failed" in printed.out and "settling_time" in printed.out
    assert "resuming, 1 of 2 chunks done" in printed.err
    df = jslew.read_sweep(out)
    assert len(df) == 6 and (df.status == 0).all()


def assert_agree(a: pd.DataFrame, b: pd.DataFrame):
    """Same parameters, statuses and failed (NaN) summaries; the summaries to the
    tiny sweep's tolerance (its rtol 1e-6: 1e-4 on the summaries)."""
    assert a["status"].tolist() == b["status"].tolist()
    assert a["settled"].tolist() == b["settled"].tolist()
    np.testing.assert_array_equal(a[["C1", "k_p"]].to_numpy(), b[["C1", "k_p"]].to_numpy())
    for s in SUMMARIES:
        np.testing.assert_array_equal(np.isnan(a[s]), np.isnan(b[s]), err_msg=s)
        np.testing.assert_allclose(a[s], b[s], rtol=1e-4, err_msg=s)  # NaN == NaN


def test_default_lockstep_agrees_with_vmap(local, local_vmap):
    """The default, `batching = "auto"`, is lockstep (`jslew.simulate_batch`: a
    chunk's members share steps): the same summaries as `vmap` to the solver's
    tolerance, the diverging and the invalid samples failed alone with the same
    statuses; with sensitivities `auto` is `vmap`, and lockstep refuses them."""
    assert tiny_config().batching == "auto"
    assert tiny_config().resolved_batching == "lockstep"
    assert tiny_config(sensitivities=True).resolved_batching == "vmap"
    assert tiny_config().fingerprint() == tiny_config(batching="lockstep").fingerprint()
    assert tiny_config().fingerprint() != tiny_config(batching="vmap").fingerprint()
    (_, df), (_, ref) = local, local_vmap
    assert_agree(df, ref)
    # Shared steps: every member of a chunk reports the chunk's; with vmap each its
    # own (the invalid sample, frozen at once, a handful).
    assert df["num_steps"].iloc[:4].nunique() == 1
    assert ref["num_steps"][INVALID] < ref["num_steps"][0] / 2
    with pytest.raises(ValueError, match="key 'simulation.batching'"):
        tiny_config(batching="lockstep", sensitivities=True)


def test_lockstep_chunk_at_max_steps_is_solved_again_per_sample(local_vmap):
    """A lockstep chunk whose hard member reaches `max_steps` fails as a whole; the
    runner solves it again with `vmap`, so that only that member fails: the diverging
    sample needs thousands of steps, its chunk companion under 100."""
    _, ref = local_vmap
    runner = chunk_runner(tiny_config(max_steps=300), 4)
    assert runner.fallback is not None
    pending = runner.dispatch(tiny_samples()[4:])
    assert (np.asarray(pending[2][0]["status"])[:2] == MAX_STEPS).all()  # before
    res = runner.collect(pending)
    assert res["status"].tolist() == [MAX_STEPS, 0]
    assert res["num_steps"][1] == ref["num_steps"][5]  # its own steps, as with vmap
    for s in SUMMARIES:
        np.testing.assert_allclose(res[s][1], ref[s][5], rtol=1e-12, err_msg=s)
    assert chunk_runner(tiny_config(batching="vmap"), 4).fallback is None


def _damage(store, chunk: int, how: str) -> None:
    path = store.chunk_path(chunk)
    if how == "truncated":
        path.write_bytes(path.read_bytes()[:300])
    elif how == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(2000))
    elif how == "altered":  # still a valid chunk file: only its checksum tells
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["r_peak_root_strain"] = arrays["r_peak_root_strain"] * 2.0
        np.savez(path, **arrays)
    else:
        raise AssertionError(how)


@pytest.mark.parametrize("how", ["truncated", "random bytes", "altered"])
def test_damaged_chunk_is_named_and_recomputed(local, tmp_path, capsys, how):
    """Issue 12 item 5: a truncated chunk was a BadZipFile traceback naming no file
    and never recomputed; an altered one went silently into sweep.parquet."""
    import shutil

    src, ref = local
    out = tmp_path / "sweep"
    shutil.copytree(src, out)
    store = SweepStore(out)
    assert set(store.manifest()["chunk_sha256"]) == {"0", "1"}
    _damage(store, 1, how)
    with pytest.raises(ValueError, match=r"chunk-000001\.npz: "):
        SweepStore(out).gather()  # the table is never built from it
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    argv = ["sweep", str(cfg), "--out", str(out), "--resume", "--no-progress"]
    assert main(argv) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if "chunk-" in line]
    assert len(err) == 1 and str(store.chunk_path(1)) in err[0]
    assert "fails its sha256 checksum in the manifest (damaged or altered)" in err[0]
    assert "recomputing it" in err[0]
    assert_same_table(jslew.read_sweep(out), ref)
    assert SweepStore(out).verified() == {0, 1}


def test_chunk_without_a_checksum_is_kept_only_if_whole(local, tmp_path):
    """A run stopped between writing a chunk and recording its checksum: a chunk
    that reads back whole is kept and its checksum recorded; one that does not
    (truncated) is named and left to be recomputed."""
    import json
    import shutil

    src, _ = local
    out = tmp_path / "sweep"
    shutil.copytree(src, out)
    m = json.loads((out / "manifest.json").read_text())
    del m["chunk_sha256"]["0"], m["chunk_sha256"]["1"]
    (out / "manifest.json").write_text(json.dumps(m))
    store = SweepStore(out)
    _damage(store, 1, "truncated")
    logged = []
    assert store.verified(logged.append) == {0}
    assert len(logged) == 1 and f"{store.chunk_path(1)}: not a readable chunk" in logged[0]
    assert set(SweepStore(out).manifest()["chunk_sha256"]) == {"0"}


def test_failed_dask_start_leaves_no_sweep(local, tmp_path, capsys):
    """Issue 12 item 8: a bad --scheduler left a manifest, so the rerun was refused
    ('holds a sweep already')."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "sweep"
    argv = ["sweep", str(cfg), "--out", str(out), "--no-progress"]
    assert main([*argv, "--scheduler", str(tmp_path / "no-scheduler.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such Dask scheduler file" in err[0]
    assert not out.exists()
    assert main(argv) == 0  # the rerun starts afresh


def test_sweep_into_a_folder_with_other_files(local, tmp_path):
    """Issue 12 item 1 for sweeps: the folder's other files are left as they were;
    the sweep adds only its own; a file given as the folder is refused."""
    _, ref = local
    out = tmp_path / "d"
    (out / "sub").mkdir(parents=True)
    (out / "keep.txt").write_text("keep me\n")
    (out / "sub" / "inner.txt").write_text("me too\n")
    df = run_sweep(tiny_config(), out, samples=tiny_samples(), progress=False)
    assert_same_table(df, ref)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["keep.txt", "sub", "manifest.json", "samples.npy", "chunks", "sweep.parquet",
         "traces.parquet", "plots"]
    )  # fmt: skip
    assert (out / "keep.txt").read_text() == "keep me\n"
    assert (out / "sub" / "inner.txt").read_text() == "me too\n"
    with pytest.raises(ValueError, match="keep.txt exists and is not a folder"):
        run_sweep(tiny_config(), out / "keep.txt", samples=tiny_samples(), progress=False)
    assert (out / "keep.txt").read_text() == "keep me\n"


def test_sweep_config_takes_solve_options():
    """`SweepConfig(options=...)` sets the `[simulation]` solver keys; a key that says
    otherwise, a first step, or a solver the config cannot name is refused in one line;
    `solve_options` gives them back as one object."""
    import diffrax

    cfg = tiny_config()
    fields = dict(parameters=cfg.parameters, n_samples=cfg.n_samples)
    options = jslew.SolveOptions(rtol=1e-7, max_steps=5000, solver=diffrax.Tsit5())
    c = SweepConfig(**fields, options=options)
    assert (c.rtol, c.atol, c.max_steps, c.solver) == (1e-7, 1e-10, 5000, "Tsit5")
    assert c.solve_options == jslew.SolveOptions(
        rtol=1e-7, atol=1e-10, solver=diffrax.Tsit5(), max_steps=5000, divergence_bound=1e6
    )
    assert SweepConfig(**fields, rtol=1e-7, options=options) == c
    with pytest.raises(jslew.InvalidInput, match=r"^SweepConfig: rtol = 1e-06 and options.rtol"):
        SweepConfig(**fields, rtol=1e-6, options=options)
    with pytest.raises(jslew.InvalidInput, match=r"^SweepConfig.options.dt0 = 0.01: must be None"):
        SweepConfig(**fields, options=jslew.SolveOptions(dt0=0.01))
    with pytest.raises(jslew.InvalidInput, match=r"^SweepConfig.options.solver = .*Kvaerno5"):
        SweepConfig(**fields, options=jslew.SolveOptions(solver=diffrax.Kvaerno5()))
