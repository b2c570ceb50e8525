"""The Eigensystem Realization Algorithm's entry point: `era` realises a free decay
at a given order, or at the order `choose_order` picks (`jslew.analysis._realisation` holds
the realisation and its indicators, `jslew.analysis._stabilisation` the order choice)."""

from __future__ import annotations

from ._realisation import (
    DEFAULT_CMI_THRESHOLD,
    EraResult,
    _check_int,
    _hankel_sizes,
    _Realiser,
)
from ._stabilisation import (
    DEFAULT_NOISE_FACTOR,
    _check_data,
    _check_hankel_span,
    _check_tols,
    _prepare_and_choose,
    _realise,
)


def era(
    y,
    dt: float,
    *,
    order: int | None = None,
    rows: int | None = None,
    cols: int | None = None,
    max_order: int = 40,
    cmi_threshold: float = DEFAULT_CMI_THRESHOLD,
    freq_tol: float = 0.01,
    damp_tol: float = 0.05,
    noise_factor: float = DEFAULT_NOISE_FACTOR,
) -> EraResult:
    r"""Identify modes from a multi-output free decay with the Eigensystem
    Realization Algorithm (Juang & Pappa 1985).

    The block Hankel matrices $H_0 = H(0)$ and $H_1 = H(1)$ are built from the
    samples themselves (see the module docstring), $H_0 = U\Sigma V^T$, and the
    order-$n$ realisation is $A = \Sigma_n^{-1/2} U_n^T H_1 V_n \Sigma_n^{-1/2}$,
    $C = [U_n \Sigma_n^{1/2}]_{1:m}$. Each eigenvalue $z$ of $A$ gives
    $\lambda = \log(z)/\Delta t$; a complex pair is reported once (the member
    with $\operatorname{Im} z > 0$), a real eigenvalue as a real pole.

    Accuracy indicators (Pappa, Elliott & Schenk 1993), per mode with
    eigenvector $\psi$ and mode shape $\phi = C\psi$:

    - **MPC**: $|\phi^T\phi|^2 / (\phi^H\phi)^2$, 1 when all sensors move in
      phase (a real normal mode), 0 for a travelling-wave-like shape.
    - **EMAC** $= \mathrm{EMAC}_\text{out} \cdot \mathrm{EMAC}_\text{in}$.
      $\mathrm{EMAC}_\text{out}$ compares the final block row of the modal
      observability matrix $U_n\Sigma_n^{1/2}\psi$ with the first block row
      propagated, $\phi z^{r-1}$; $\mathrm{EMAC}_\text{in}$ compares the
      identified modal amplitude history $\hat q_k$ (row of
      $\Psi^{-1}\Sigma_n^{1/2}V_n^T$) with its least-squares ideal $b z^k$ at
      every column $k$, weighted by $|b z^k|^2$. Each element scores
      $\min(|a|/|b|, |b|/|a|)\cdot\max(0, 1 - |\Delta\angle|/45^\circ)$, and
      the elements are averaged with the weights given ($|\phi_i|^2$ for the
      output EMAC). With a single free-decay "input" Pappa's final-column
      comparison would sit below the noise floor for any mode that has decayed
      within the window, hence the energy weighting.
    - **MAC** (modal amplitude coherence, Juang & Pappa 1985):
      $|\bar q^H \hat q| / (\|\bar q\|\,\|\hat q\|)$, $\bar q_k = b z^k$,
      reported alongside (not part of the CMI).
    - **CMI** $= 100\cdot\mathrm{EMAC}\cdot\mathrm{MPC}$ in %.

    A mode is `is_structural` when $\mathrm{CMI} \ge$ `cmi_threshold`, its damping
    is not negative (a free decay has no growing mode) and, for a pair, the samples
    the Hankel matrices use ($r + c$, spanning $D = (r + c - 1)\Delta t$) hold at
    least two of its damped periods, $\operatorname{Im}\lambda\, D \ge 4\pi$; a
    mode failing any is noise (`jslew.analysis._stabilisation.noise_reasons` says
    which rule).

    **Arguments:**

    - `y`: outputs, shape `(T, m)` (or `(T,)` for one output), sampled at `dt`,
      starting at the beginning of the free decay (see [`free_decay_window`][]).
      Remove a non-zero settled offset first, or it appears as a real pole at
      $\lambda \approx 0$.
    - `dt`: sampling interval in s, > 0.
    - `order`: model order $n \ge 2$ (twice the number of oscillatory modes,
      plus one per real pole). `None` (default): chosen by [`choose_order`][].
    - `rows`: block rows $r$. Default $\max(2, \lceil 4N/m \rceil,
      \min(\lceil T/50 \rceil, \lfloor 1000/m \rfloor))$, $N$ the order (or
      `max_order`), at most `T // 2`: at least four Hankel rows per state, and
      block rows spanning 2 % of the record. The block rows must span a fair
      fraction of the slowest period for its damping to come out accurately
      (`tests/test_era_options.py`: on an oversampled record the default misses
      the slowest mode's damping, the largest Hankel matrix finds it); for a
      heavily oversampled record, low-pass filter and decimate first, or pass a
      larger `rows`: [`largest_hankel`][] gives the largest the window allows
      within a memory cap (`jslew era`'s default).
    - `cols`: columns $c$. Default `T - rows` (all samples used).
    - `max_order`: the largest order [`choose_order`][] considers (reduced to
      $\min(\text{max\_order}, rm, c)$ when the window is short).
    - `cmi_threshold`: the CMI in % a mode needs to be `is_structural` (default
      50), beside the damping and period rules below.
    - `freq_tol`, `damp_tol`, `noise_factor`: passed to [`choose_order`][] when
      `order=None`.

    **Returns:**

    An [`EraResult`][].

    **Raises:**

    `ValueError` (`jslew.InvalidInput`) for NaN/inf or a constant `y`, a dead
    output (constant or all zeros, varying by less than one step of its own
    quantisation, or with a standard deviation below 1e-6 of the largest output's:
    `jslew.analysis._windows.dead_channels`), `dt <= 0`, `order < 2`, a window from
    which no mode can be reported (5 samples or fewer: two periods of the lowest
    reportable frequency, $2/D$, must fit below the Nyquist frequency; the same for
    the $r + c$ samples given `rows` and `cols` use), a window too short for the
    order ($r + c \le T$, $rm \ge n$ and $c \ge n$ are needed), or an order beyond
    the numerical rank of $H_0$.
    """
    arr, dt = _check_data(y, dt)
    _check_tols(freq_tol, damp_tol, cmi_threshold, noise_factor)
    T, m = arr.shape
    if order is None:
        order, reason, real = _prepare_and_choose(
            arr,
            dt,
            rows,
            cols,
            max_order,
            freq_tol,
            damp_tol,
            cmi_threshold,
            noise_factor,
        )
    else:
        order = _check_int(
            "order", order, 2, "the model order; an oscillatory mode needs two states"
        )
        rows, cols, n_max = _hankel_sizes(T, m, order, rows, cols, clip=False)
        _check_hankel_span(rows, cols, dt)
        real = _Realiser(arr, dt, rows, cols, n_max)
        reason = "given"
    modes, reals, a, c, x0 = _realise(real, order, cmi_threshold)
    return EraResult(
        modes=modes,
        real_poles=reals,
        order=order,
        singular_values=real.s.copy(),
        dt=dt,
        rows=real.rows,
        cols=real.cols,
        order_reason=reason,
        a=a,
        c=c,
        x0=x0,
    )
