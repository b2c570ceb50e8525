"""Benchmark: a command's start-up (issue 35), this tree beside a baseline revision in
the same run.

For each tree (this one, and `--baseline REV` checked out in a temporary git worktree)
it times, in fresh interpreters, the wall time of: `jslew --help`; `jslew fit --help`;
`import jax`; `import jslew`; `import fitting`; and a warm `jslew fit` process (the
bundled example's records, `--starts 1`, a compilation cache warmed by one run first,
so that the time is start-up, imports, reading and the cached fit). Each figure is the
median of `--repeats` runs, the trees alternating so that a slower minute of a shared
machine falls on both. Then `python -X importtime -c "import fitting; from jslew.cli
import main"` for each tree: the top entries by cumulative time.

    python benchmarks/startup.py [--baseline d21a575] [--repeats 5] [--top 8]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "jslew", "examples")

#: What is timed: a name and the interpreter's arguments (`{out}`: a scratch folder).
COMMANDS = {
    "jslew --help": ["-c", "import sys; from jslew.cli import main; sys.exit(main(['--help']))"],
    "jslew fit --help": [
        "-c",
        "import sys; from jslew.cli import main; sys.exit(main(['fit', '--help']))",
    ],
    "import jax": ["-c", "import jax"],
    "import jslew": ["-c", "import jslew"],
    "import fitting": ["-c", "import fitting"],
    "warm jslew fit process": [
        "-c",
        "import sys; from jslew.cli import main; sys.exit(main(['fit', '--air', "
        f"'{EXAMPLES}/air.csv', '--vacuum', '{EXAMPLES}/vacuum.csv', '--starts', '1', "
        "'--json', '{out}/fit.json']))",
    ],
}


def _run(tree: str, args: list[str], env: dict) -> float:
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, *args],
        cwd=tree,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - t


def _importtime(tree: str, env: dict, top: int) -> list[tuple[float, str]]:
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import fitting; from jslew.cli import main"],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    rows = []
    for line in done.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit():
            rows.append((int(parts[1]) / 1e6, parts[2].strip()))
    return sorted(rows, reverse=True)[:top]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="d21a575", help="the revision to compare with")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--top", type=int, default=8)
    opts = ap.parse_args()

    with tempfile.TemporaryDirectory() as scratch:
        base = os.path.join(scratch, "baseline")
        subprocess.run(
            ["git", "-C", ROOT, "worktree", "add", "--detach", "-q", base, opts.baseline],
            check=True,
        )
        try:
            trees = {"this tree": ROOT, f"baseline {opts.baseline}": base}
            envs = {}
            for name, tree in trees.items():
                cache = os.path.join(scratch, f"cache-{len(envs)}")
                out = os.path.join(scratch, f"out-{len(envs)}")
                os.makedirs(out)
                envs[name] = (dict(os.environ, PYTHONPATH=tree, JSLEW_CACHE_DIR=cache), out)
            times: dict[tuple[str, str], list[float]] = {}
            for name, tree in trees.items():  # warm each tree's program cache once
                env, out = envs[name]
                args = [a.replace("{out}", out) for a in COMMANDS["warm jslew fit process"]]
                _run(tree, args, env)
            for _ in range(opts.repeats):
                for what, args in COMMANDS.items():
                    for name, tree in trees.items():
                        env, out = envs[name]
                        args_here = [a.replace("{out}", out) for a in args]
                        times.setdefault((what, name), []).append(_run(tree, args_here, env))

            machine = platform.processor() or platform.machine()
            print(f"machine: {machine}, {os.cpu_count()} CPUs; median of {opts.repeats} runs, s")
            names = list(trees)
            print(f"| what | {' | '.join(names)} | ratio |")
            print("| --- |" + " ---: |" * (len(names) + 1))
            for what in COMMANDS:
                med = [statistics.median(times[(what, n)]) for n in names]
                cells = " | ".join(f"{m:.2f}" for m in med)
                print(f"| {what} | {cells} | {med[1] / med[0]:.1f}x |")
            for name, tree in trees.items():
                print(f"\n`-X importtime` of `import fitting; from jslew.cli import main`, {name}:")
                for secs, module in _importtime(tree, envs[name][0], opts.top):
                    print(f"  {secs:6.3f} s  {module}")
        finally:
            subprocess.run(["git", "-C", ROOT, "worktree", "remove", "--force", base], check=False)


if __name__ == "__main__":
    main()
