"""Write tests/data/example_closeloop.json: what `jslew closeloop --example` reports,
the reference that tests/test_example.py holds the house to across restructures.

Run from a checkout whose result is the reference (the commit and machine go into
the file; run it with that checkout as the current folder):
`python tests/data/make_example_golden.py REPORT_DIR` where REPORT_DIR is
the `--out` folder of `jslew closeloop --example --out REPORT_DIR`.
"""

import json
import pathlib
import platform
import subprocess
import sys

KEYS = ("selected_effects", "explained", "error_before", "error_after", "noise_floor")


def _cpu() -> str:
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(report_dir: str) -> None:
    rep = json.loads((pathlib.Path(report_dir) / "report.json").read_text())
    here = pathlib.Path(__file__).resolve().parent
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=pathlib.Path.cwd(), capture_output=True, text=True
    ).stdout.strip()
    golden = {k: rep[k] for k in KEYS}
    golden.update(
        params_before=rep["params_before"],
        params_after=rep["params_after"],
        stderr_before=rep["stderr_before"],
        stderr_after=rep["stderr_after"],
        vacuum_from_air={k: rep["vacuum_from_air"][k] for k in ("error_before", "error_after")},
        candidates=[c["effect"] for c in rep["candidates"]],
        made_by={"commit": commit, "machine": _cpu()},
    )
    (here / "example_closeloop.json").write_text(json.dumps(golden, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
