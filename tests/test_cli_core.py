"""The core CLI contract: `jslew simulate`, `jslew modes`, errors."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jslew
from jslew.cli._main import main

ROOT = Path(__file__).resolve().parents[1]


def test_simulate_writes_canonical_trace(tmp_path):
    out = tmp_path / "air.csv"
    png = tmp_path / "air.png"
    rc = main(
        [
            "simulate",
            "--atmosphere",
            "air",
            "--controller",
            "output_feedback",
            "--slew-deg",
            "30",
            "--t-end",
            "4",
            "--rate",
            "10",
            "--out",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert rc == 0
    tr = jslew.read_trace(out)
    assert tr.channel_names == ("e_p", "e_o1", "e_o2", "e_o3", "e_a")
    assert (tr.atmosphere, tr.controller, tr.slew_deg) == ("air", "output_feedback", 30.0)
    assert np.allclose(tr.t, np.arange(41) / 10)
    assert np.isclose(tr.channels["e_p"][0], -0.17 * np.pi / 6)
    assert png.stat().st_size > 1000


def test_modes_json(tmp_path, capsys):
    path = tmp_path / "modes.json"
    assert (
        main(
            [
                "modes",
                "--atmosphere",
                "vacuum",
                "--controller",
                "torque_shaping",
                "--json",
                str(path),
            ]
        )
        == 0
    )
    rows = json.loads(path.read_text())
    assert [r["mode"] for r in rows] == [1, 2, 3]
    assert {"mode", "frequency_hz", "damping_pct"} <= set(rows[0])
    assert abs(rows[0]["damping_pct"] - 33.8) < 0.05
    assert "frequency_hz" in capsys.readouterr().out


def test_bad_options_exit_nonzero_with_one_line(tmp_path, capsys):
    assert main(["modes", "--modes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--modes = 0: must be >= 1" in err[0]
    assert main(["simulate", "--t-end", "-1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "--t-end = -1.0: must be > 0" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("cmd", [[], ["simulate"], ["modes"], ["paper"]])
def test_every_command_has_help(cmd):
    r = subprocess.run(
        [sys.executable, "-m", "jslew.cli._main", *cmd, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and "usage: jslew" in r.stdout


@pytest.mark.parametrize(
    "option, value",
    [("--slew-deg", "nan"), ("--slew-deg", "inf"), ("--t-end", "nan"), ("--rate", "-inf")],
)
def test_non_finite_numbers_refused_at_parsing(tmp_path, capsys, option, value):
    """Issue 12 item 6: `--slew-deg nan` was an equinox traceback about max_steps."""
    out = tmp_path / "x.csv"
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", f"{option}={value}", "--out", str(out)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"jslew simulate: error: argument {option}: '{value}' is not finite")
    assert not out.exists()


def test_fit_refuses_an_absurd_cell_naming_it(tmp_path, capsys):
    """Issue 12 item 6: a 1e308 cell made `jslew fit` weigh its channel 0 (its scale
    overflowed), silently; now the file is refused before any fitting."""
    src = (ROOT / "jslew" / "examples" / "vacuum.csv").read_text().splitlines()
    header = next(i for i, line in enumerate(src) if line.startswith("t,"))
    fields = src[header + 40].split(",")
    fields[2] = "1e308"
    src[header + 40] = ",".join(fields)
    path = tmp_path / "vacuum.csv"
    path.write_text("\n".join(src) + "\n")
    assert main(["fit", "--vacuum", str(path), "--json", str(tmp_path / "fit.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert f"vacuum.csv, line {header + 41}: field 3 (e_o1) = 1e308: must be finite" in err[0]
    assert not (tmp_path / "fit.json").exists()


def test_simulate_keeps_out_when_the_plot_fails(tmp_path, capsys, monkeypatch):
    """Issue 12 item 8: `--out` was replaced although `--plot` then failed. Both are
    written to temporaries and land together, or neither does."""
    import jslew.io._plots

    out = tmp_path / "trace.csv"
    out.write_text("the user's old trace\n")

    def disk_full(traces, path):
        with open(path, "w") as f:
            f.write("half a png")
        raise OSError(28, "No space left on device", path)

    monkeypatch.setattr(jslew.io._plots, "plot_slew", disk_full)  # imported as it runs
    argv = ["simulate", "--t-end", "1", "--rate", "10", "--out", str(out)]
    assert main([*argv, "--plot", str(tmp_path / "plot.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"cannot write {tmp_path / 'plot.png'}: No space left" in err[0]
    assert out.read_text() == "the user's old trace\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.csv"]


def test_requests_beyond_the_memory_limit_are_refused_before_any_work(tmp_path, capsys):
    """Issue 12 item 4: `jslew simulate --t-end 1e7` was killed by the kernel at 24 GB and
    a sweep of 1e11 samples died with a MemoryError. The memory is estimated from the
    request and refused, estimate and limit named, before anything is allocated or
    written (so these are fast)."""
    out = tmp_path / "x.csv"
    argv = ["simulate", "--t-end", "1e7", "--out", str(out), "--max-memory", "4GB"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1000000001 samples" in err[0], err
    assert re.search(r"needs about [0-9.]+ TB of memory, above the limit of 4 GB", err[0])
    assert "--max-memory" in err[0] and not out.exists()
    # A small request is under even a small limit; a larger one is not.
    assert main(["simulate", "--t-end", "4", "--rate", "10", "--out", str(out),
                 "--max-memory", "1MB"]) == 0  # fmt: skip
    assert main(["simulate", "--t-end", "20", "--rate", "1e4", "--out", str(out),
                 "--max-memory", "1MB"]) == 2  # fmt: skip
    assert "above the limit of 1 MB" in capsys.readouterr().err
    assert main(["simulate", "--t-end", "4", "--out", str(out), "--max-memory", "lots"]) == 2
    assert "--max-memory = 'lots': write a size such as 4GB" in capsys.readouterr().err

    config = tmp_path / "big.toml"
    config.write_text(
        "[sampling]\nn_samples = 100000000000\n"
        '[parameters]\nC1 = { dist = "uniform", low = 2.0, high = 3.5 }\n'
    )
    sweep = tmp_path / "sweep"
    assert main(["sweep", str(config), "--out", str(sweep), "--max-memory", "4GB"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{config}: the sweep of 100000000000 samples needs about" in err[0]
    assert "above the limit of 4 GB" in err[0] and not sweep.exists()


def test_a_failed_solve_inside_a_command_is_one_line(tmp_path, capsys, monkeypatch):
    """A failed solve is a `jslew.SolveError` (a `JslewError`) with its status's
    message: the command prints it in one line and exits 2 instead of a traceback.
    Here the model breaks a physical rule, so the solve refuses it without stepping."""
    import jax

    import jslew.cli._simulate as cli_simulate

    def failing(args):
        bad = jax.jit(lambda e: jslew.set_parameters(jslew.paper(n_modes=2), {"EI": e}))(-1.0)
        jslew.simulate(bad, np.linspace(0.0, 1.0, 11))

    monkeypatch.setattr(cli_simulate, "run_simulate", failing)
    assert main(["simulate", "--t-end", "1", "--out", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "jslew simulate: error: jslew.simulate: invalid parameter: Panel.EI: must be finite and > 0"
    ]


def test_the_command_line_catches_jslews_refusals_only(tmp_path, capsys, monkeypatch):
    """The CLI catches `jslew.JslewError` (and the operating system's `OSError`), not
    every exception: a bug keeps its traceback rather than passing for a refusal."""
    import jslew.cli._simulate as cli_simulate

    def refusing(args):
        raise jslew.JslewError("jslew.simulate: a refusal\nand a second line")

    def buggy(args):
        raise RuntimeError("a bug")

    out = str(tmp_path / "x.csv")
    monkeypatch.setattr(cli_simulate, "run_simulate", refusing)
    assert main(["simulate", "--t-end", "1", "--out", out]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "jslew simulate: error: jslew.simulate: a refusal"
    ]
    monkeypatch.setattr(cli_simulate, "run_simulate", buggy)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["simulate", "--t-end", "1", "--out", out])
