"""The baseline fit's free parameters: `C1`, `C2`, `C_v`, in the coordinates the
close-the-loop baseline and `jslew fit` free them (signed where the truth may be 0).

Their own module, below the loop: `jslew fit` frees them so too, and imports this, not
the loop (whose statistics pull in `scipy.signal`: 1.8 s of a `jslew fit` process).
"""

from __future__ import annotations

from ._problem import FreeParameter

#: Baseline free parameters (signed coordinates for those whose truth may be 0).
BASELINE = (
    FreeParameter("C1"),
    FreeParameter("C2", transform="identity", initial=0.0),
    FreeParameter("C_v", transform="identity", initial=1e-5),
)


def baseline_parameters(drag: str) -> tuple[FreeParameter, ...]:
    """`BASELINE`, with `C1` signed too for the `reduced` drag model: on an
    output-feedback slew its best fit puts all the drag in `C2`, where a log
    coordinate for `C1` runs off towards 0 and Levenberg-Marquardt does not converge
    (MODEL-SPEC section 2 says why that model fails there)."""
    if drag != "reduced":
        return BASELINE
    return (FreeParameter("C1", transform="identity", initial=2.78), *BASELINE[1:])
