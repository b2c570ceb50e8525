"""Issue 33 item 13: Ctrl-C ends a command with one line and leaves nothing half-written."""

from __future__ import annotations

from jslew.cli import main
from jslew.io._atomic import atomic_path


def test_ctrl_c_is_one_line_and_keeps_the_old_file(tmp_path, capsys, monkeypatch):
    """A KeyboardInterrupt in the middle of writing an output: exit 130, one line on
    stderr, the user's old file byte for byte, no temporary left beside it."""
    import jslew.cli._simulate as cli_simulate

    out = tmp_path / "trace.csv"
    out.write_text("the user's old trace\n")

    def interrupted(args):
        with atomic_path(args.out) as tmp, open(tmp, "w") as f:
            f.write("half a trace")
            f.flush()
            raise KeyboardInterrupt

    monkeypatch.setattr(cli_simulate, "run_simulate", interrupted)
    assert main(["simulate", "--t-end", "1", "--rate", "10", "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jslew simulate: interrupted (Ctrl-C)"), err
    assert out.read_text() == "the user's old trace\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trace.csv"]
