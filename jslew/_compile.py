"""How jslew's and fitting's programs are compiled.

`COMPILER_OPTIONS` are the XLA options every compiled program of the project gets
where they are compiled from the host (`filter_jit`, and
`jax.jit(..., compiler_options=COMPILER_OPTIONS)` where a plain `jax.jit` is needed),
and that the CLI sets for its whole process (`XLA_FLAGS`, before JAX starts):

- `xla_cpu_use_fusion_emitters = False`: XLA:CPU's default MLIR fusion emitters compile
  these programs (loops over many small fused kernels) about 1.6x slower than its
  classic emitters, and run them no faster: measured on `jslew.simulate` (compile
  1.24 -> 0.68 s, run unchanged) and the joint fit (compile 3.0 -> 1.9 s, run 170 ->
  150 ms; `benchmarks/README.md`). Other backends ignore the option.
"""

from __future__ import annotations

import os

import equinox as eqx

COMPILER_OPTIONS: dict[str, object] = {"xla_cpu_use_fusion_emitters": False}


def filter_jit(fun):
    """`equinox.filter_jit(fun)` with `COMPILER_OPTIONS`, for the functions the
    project calls from the host only (fits, lab traces, sweep chunks): JAX refuses
    compiler options on a jit nested in another trace, so `jslew.simulate` and the
    other functions users may call inside their own `jax.jit` keep plain
    `equinox.filter_jit`. The CLI sets the option process-wide (`jslew._cli`)."""
    return eqx.filter_jit(fun, compiler_options=COMPILER_OPTIONS)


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
