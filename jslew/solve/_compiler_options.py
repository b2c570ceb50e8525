"""The XLA options every compiled program of the project gets.

`COMPILER_OPTIONS` go to the programs compiled from the host (`jslew.internal.filter_jit`,
and `jax.jit(..., compiler_options=COMPILER_OPTIONS)` where a plain `jax.jit` is
needed), and the CLI and the test suite set them for their whole process
(`set_process_flags`, before JAX starts):

- `xla_cpu_use_fusion_emitters = False`: XLA:CPU's default MLIR fusion emitters compile
  these programs (loops over many small fused kernels) slower than its classic
  emitters, and run them no faster (`benchmarks/README.md`, simulate and fit). Other
  backends ignore the option.

The standard library only: the CLI sets the flags before it imports JAX.
"""

from __future__ import annotations

import os

COMPILER_OPTIONS: dict[str, object] = {"xla_cpu_use_fusion_emitters": False}


def set_process_flags() -> None:
    """Give every program of this process `COMPILER_OPTIONS`, through `XLA_FLAGS`: for
    the CLI and the test suite, which call this before JAX starts its backends (after,
    it changes nothing). An option the user already set in `XLA_FLAGS` is kept."""
    flags = os.environ.get("XLA_FLAGS", "")
    for name, value in COMPILER_OPTIONS.items():
        if name not in flags:
            text = str(value).lower() if isinstance(value, bool) else str(value)
            flags = f"{flags} --{name}={text}".strip()
    os.environ["XLA_FLAGS"] = flags
