"""One simulator of a whole record: the linear quarter car of contract §1 plus terms (model/terms.py).

``simulate_record(params, dt, inputs, terms)`` -> outputs (N, 2) = [x1, x2] at t_n = n·dt, from
rest, inputs held per sample (contract §1's causality; ``hold=FIRST_ORDER``: linear from each sample
to the next instead, for data sampled at points, exact on the linear path and in the delay's
partial steps, by substeps in the loop; ``hold=MIDPOINT``: each sample held over the half steps
either side of its stamp, the held model read half a step later). It picks the evaluation from the
terms:

* linear terms only (extra inputs, piecewise-constant coefficients, a sensor delay): the fast path,
  the exact ZOH recursion in modal form, the state carried across a change of c1, k1 with
  positions and velocities continuous (as :meth:`StateSpaceStepper.set_params`): with more than
  ``BATCHED_FROM`` coefficient segments all of them in one compiled pass from one batched
  eigen-decomposition (:func:`_linear_batched`), else (or where a segment's modal form is not
  safe) one call per segment (:func:`~tire_start_ros.model.recursion.modal_recursion`, the block
  exponential where needed);
* a force of the state or a contact: the per-sample loop, compiled
  (:mod:`~tire_start_ros.model.compiled_loop`), the exact ZOH step of the stepper (the same
  matrices as :func:`~tire_start_ros.model.state_space.discretize`, the same sum as
  :func:`~tire_start_ros.model.state_space.zoh_step`) with every force held over its (sub)step.

Both use the one discretisation of the node's stepper (:func:`~tire_start_ros.model.state_space.
modal_matrices` of the modal form, the block exponential where that is not safe) and the forces of
:mod:`~tire_start_ros.model.state_space`. The delay is exact for held inputs:
x(t_n − τ) = Φ(dt − f) z_{n−m−1} + Γ(dt − f) u_{n−m−1} with τ = m·dt + f; a negative delay (the
outputs lead) x(t_n + |τ|) = Φ(f) z_{n+m} + Γ(f) u_{n+m} with |τ| = m·dt + f, the last samples
whose future lies beyond the record held at the last state the record defines.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.recursion import modal_recursion, simulate_recursion
from tire_start_ros.model.state_space import (
    W,
    batched_modal_forms,
    continuous,
    discretize,
    discretize_first_order,
    first_order_weights,
    modal_matrices,
    prefetch_continuous,
    strut_force,
    tire_force,
)
from tire_start_ros.model.terms import (
    NO_TERMS,
    STRUT,
    WHEEL,
    Coefficients,
    OutputDelay,
    OutputScale,
    StateForce,
    Terms,
)

# How an input sample is taken over its step: held (the node's, the contract's convention), linear
# to the next sample (a logger that sampled a smooth signal at points), or held over the half steps
# either side of its stamp (the same logger: each sample the signal at its cell's centre, the
# midpoint rule, whose error is half the trapezoid's; not the seed's rectangles, whose cells start
# at the stamps, the contract's hold). The diagnosis chooses between them
# (analysis/diagnosis/run.py).
ZERO_ORDER = "zero_order"
FIRST_ORDER = "first_order"
MIDPOINT = "midpoint"
HOLDS = (ZERO_ORDER, FIRST_ORDER, MIDPOINT)
FIRST_ORDER_SUBSTEPS = 4  # the per-sample loop's substeps at least, for inputs linear over a step
BATCHED_FROM = 2  # segments above which the linear path runs them all in one compiled pass
C_OUT = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
EYE4 = np.eye(4)
Segment = tuple[int, int, QuarterCarParams]

__all__ = ["C_OUT", "STRUT", "WHEEL", "linear_outputs", "linear_states", "physical_states",
           "simulate_record", "strut_force", "tire_force"]


# --- the linear fast path ------------------------------------------------------------------------


def next_inputs(u: np.ndarray) -> np.ndarray:
    """u[n+1] for each n, the last sample repeated: the end values of the steps of a first-order
    hold (an input linear from u[n] to u[n+1] over each step; the record's last step held)."""
    return np.concatenate([u[1:], u[-1:]]) if len(u) else u


def _block(p: QuarterCarParams, dt: float, u: np.ndarray, C: np.ndarray, s0: np.ndarray | None,
           u_next: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """C z_n (N, p) and z_N of the exact recursion with constant coefficients, from s0: inputs held
    over each step (ZOH), or linear from u[n] to ``u_next[n]`` (first-order hold)."""
    A, B, modal = continuous(p)
    if u_next is not None:  # the same recursion with the step's start and end values as inputs
        u = np.hstack([u, u_next])
    if modal is None or len(u) == 0:
        if u_next is None:
            Phi, Gamma = discretize(p, dt)
        else:
            Phi, Gamma0, Gamma1 = discretize_first_order(p, dt)
            Gamma = np.hstack([Gamma0, Gamma1])
        return simulate_recursion(Phi, Gamma, C, u, s0)
    V, lam, Vinv, VinvB = modal
    mu = np.exp(lam * dt)
    if u_next is None:
        return modal_recursion(V, Vinv, mu, (np.expm1(lam * dt) / lam)[:, None] * VinvB, C, u, s0)
    g, w1 = first_order_weights(lam, dt)
    gamma = np.hstack([(g - w1)[:, None] * VinvB, w1[:, None] * VinvB])
    return modal_recursion(V, Vinv, mu, gamma, C, u, s0)


def _linear(segments: list[Segment], dt: float, u: np.ndarray, C: np.ndarray,
            u_next: np.ndarray | None = None) -> np.ndarray:
    """C z_n over the record, segment by segment, v1 = w + (k1/m1) zr continuous across a change
    (zr at the change: held from the sample before, or, linear, the sample's own)."""
    out = np.empty((len(u), C.shape[0]))
    s = np.zeros(4)
    r_prev = None
    if len(segments) > 2:
        prefetch_continuous([q for _, _, q in segments])
    for a, b, q in segments:
        r = q.k1 / q.m1
        if r_prev is not None:
            s[W] += (r_prev - r) * u[a - 1 if u_next is None else a, 1]
        out[a:b], s = _block(q, dt, u[a:b], C, s, None if u_next is None else u_next[a:b])
        r_prev = r
    return out


def _linear_batched(forms: tuple[np.ndarray, ...], p: QuarterCarParams, bounds: list[int], c1: np.ndarray,
                    k1: np.ndarray, dt: float, u: np.ndarray, C: np.ndarray,
                    u_next: np.ndarray | None = None) -> np.ndarray:
    """What :func:`_linear` computes, for all segments in one compiled pass (a record's warm-up
    has tens of segments; per segment in Python they cost more than the recursion itself), from
    their modal forms (:func:`~tire_start_ros.model.state_space.batched_modal_forms`)."""
    from tire_start_ros.model.compiled_modal import segmented_modal_filter  # numba: loaded by the first call

    V, lam, Vinv, VinvB = forms
    mu = np.exp(lam * dt)
    if u_next is None:
        gamma = (np.expm1(lam * dt) / lam)[:, :, None] * VinvB
        jump_from = np.asarray(bounds[1:-1]) - 1  # zr at the change: held from the sample before
    else:
        g, w1 = first_order_weights(lam, dt)
        gamma = np.concatenate([(g - w1)[:, :, None] * VinvB, w1[:, :, None] * VinvB], axis=2)
        jump_from = np.asarray(bounds[1:-1], dtype=int)  # linear: the sample's own
        u = np.hstack([u, u_next])
    r = k1 / p.m1
    jump = np.zeros(len(c1))
    jump[1:] = (r[:-1] - r[1:]) * u[jump_from, 1]
    y = np.empty((len(u), C.shape[0]))
    segmented_modal_filter(np.ascontiguousarray(u, dtype=float), np.asarray(bounds, dtype=np.int64),
                           np.ascontiguousarray(gamma), np.ascontiguousarray(mu),
                           np.ascontiguousarray(C @ V), np.ascontiguousarray(V), np.ascontiguousarray(Vinv),
                           jump, y)
    return y


def _step_rows(forms: tuple[np.ndarray, ...], taus: list[float]) -> np.ndarray:
    """[Φ(τ) | Γ(τ)] (S, len(taus), 4, 7) of every segment's modal form (the stacks of
    :func:`~tire_start_ros.model.state_space.batched_modal_forms`) for each step length τ."""
    return np.stack([np.concatenate(modal_matrices(forms, tau), axis=2) for tau in taus], axis=1)


def linear_states(p: QuarterCarParams, dt: float, u: np.ndarray, hold: str = ZERO_ORDER) -> np.ndarray:
    """Internal states z_n = [x1, w, x2, v2] (N, 4) of the constant-coefficient model, from rest.

    MIDPOINT: the held model's states at the cell boundaries t_n − dt/2 (the effects use these
    states for their starting values, where half a step does not matter)."""
    u = np.asarray(u, float)
    return _block(p, float(dt), u, EYE4, None, _next_or_none(u, hold))[0]


def _next_or_none(u: np.ndarray, hold: str) -> np.ndarray | None:
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {', '.join(map(repr, HOLDS))}, got {hold!r}")
    return next_inputs(u) if hold == FIRST_ORDER else None


def _as_held(dt: float, terms: Terms, hold: str) -> tuple[Terms, str]:
    """MIDPOINT as the held model whose outputs lead by half a step: a sample held over
    [t_k − dt/2, t_k + dt/2) is the held one of [t_k, t_k + dt) half a step early, so
    x(t_n) = Φ(dt/2) z_n + Γ(dt/2) u_n (the negative delay's exact readout)."""
    if hold != MIDPOINT:
        return terms, hold
    return terms + Terms(outputs=(OutputDelay(-0.5 * dt),)), ZERO_ORDER


def linear_outputs(p: QuarterCarParams, dt: float, u: np.ndarray, hold: str = ZERO_ORDER) -> np.ndarray:
    """[x1, x2] (N, 2) of the constant-coefficient model, from rest (the diagnosis's baseline)."""
    if hold == MIDPOINT:
        return simulate_record(p, dt, u, NO_TERMS, hold)
    u = np.asarray(u, float)
    return _block(p, float(dt), u, C_OUT, None, _next_or_none(u, hold))[0]


def physical_states(p: QuarterCarParams, z: np.ndarray, zr: np.ndarray) -> np.ndarray:
    """[x1, v1, x2, v2] (N, 4) from internal states and the road height held from t_n."""
    x = np.array(z, dtype=float)
    x[:, W] = z[:, W] + p.k1 / p.m1 * np.asarray(zr, float)
    return x


# --- the sensor delay ------------------------------------------------------------------------------


# Every step model's matrices for a fraction tau of a step, stacked (M, 4, ·): (tau, first_order) ->
# (Phi, Gamma) or (Phi, Gamma0, Gamma1); the models are a record's segments (and the loop's flight).
StepModels = Callable[[float, bool], tuple[np.ndarray, ...]]


def _of_constants(qs: list[QuarterCarParams]) -> StepModels:
    """The matrices of each of the constants ``qs`` (cached in model/state_space.py), stacked."""

    def stacked(tau: float, first_order: bool) -> tuple[np.ndarray, ...]:
        one = discretize_first_order if first_order else discretize
        return tuple(np.stack(m) for m in zip(*(one(q, tau) for q in qs), strict=True))

    return stacked


def _of_modes(forms: tuple[np.ndarray, ...]) -> StepModels:
    """The matrices of every segment of :func:`~tire_start_ros.model.state_space.batched_modal_forms`,
    all at once."""
    return lambda tau, first_order: modal_matrices(forms, tau, first_order)


def _joined(first: StepModels, then: StepModels) -> StepModels:
    """The models of ``first``, then those of ``then``, in one stack."""
    return lambda tau, fo: tuple(np.concatenate(ab) for ab in zip(first(tau, fo), then(tau, fo), strict=True))


def _partials_into(out: np.ndarray, targets: np.ndarray, rows: np.ndarray, model_of: np.ndarray,
                   models: StepModels, tau: float, h: float, z: np.ndarray, u: np.ndarray,
                   u_next: np.ndarray | None) -> None:
    """out[targets] = [x1, x2] a time tau (< h) after the states z[rows] under the inputs u[rows]
    held over the step (or linear to ``u_next[rows]`` over the whole step h, so at
    u + (u_next − u)·tau/h after tau), each row by the matrices of its own step model
    (``model_of[row]``: an index into ``models``' stack), in one compiled pass."""
    from tire_start_ros.model.compiled_modal import partial_steps  # numba: loaded by the first call

    mats = models(tau, u_next is not None)
    outputs = [0, 2]  # x1, x2 of the state
    Phi, Gamma0 = (np.ascontiguousarray(m[:, outputs]) for m in mats[:2])
    Gamma1 = np.ascontiguousarray(mats[2][:, outputs]) if u_next is not None else Gamma0
    index = [np.ascontiguousarray(i, dtype=np.int64) for i in (targets, rows, model_of)]
    z, u = np.ascontiguousarray(z, dtype=float), np.ascontiguousarray(u, dtype=float)
    end = u if u_next is None else np.ascontiguousarray(u_next, dtype=float)
    partial_steps(out, *index, Phi, Gamma0, Gamma1, z, u, end, u_next is not None, tau / h)


def _delayed(z: np.ndarray, u: np.ndarray, model_of: np.ndarray, models: StepModels,
             h: float, delay: float, u_next: np.ndarray | None = None) -> np.ndarray:
    """[x1, x2] at t_j − delay from the states z_j and inputs u_j on a grid of step h (held, or
    linear to ``u_next``).

    ``model_of[j]``: which of ``models`` (a segment's constants, or the loop's flight model) step j
    takes, so each sample's fractional step uses the matrices of its own segment (and mode). A
    negative delay: :func:`_advanced`."""
    if delay < 0.0:
        return _advanced(z, u, model_of, models, h, -delay, u_next)
    n = len(z)
    m = int(math.floor(delay / h))
    f = delay - m * h
    out = np.zeros((n, 2))
    if f <= 1e-12 * h:  # a whole number of steps
        if m < n:
            out[m:] = z[: n - m][:, [0, 2]]
        return out
    targets = np.arange(m + 1, n)
    _partials_into(out, targets, targets - m - 1, model_of, models, h - f, h, z, u, u_next)
    return out


def _delayed_outputs(z: np.ndarray, u: np.ndarray, model_of: np.ndarray, models: StepModels,
                     h: float, delays: tuple[float, float], u_next: np.ndarray | None = None) -> np.ndarray:
    """[x1, x2], x1 at t_j − delays[0] and x2 at t_j − delays[1] (:func:`_delayed`: one pass when
    both sensors lag alike, one per output when they do not)."""
    if delays[0] == delays[1]:
        return _delayed(z, u, model_of, models, h, delays[0], u_next)
    out = np.empty((len(z), 2))
    for j, delay in enumerate(delays):
        if delay == 0.0:
            out[:, j] = z[:, 2 * j]
        else:
            out[:, j] = _delayed(z, u, model_of, models, h, delay, u_next)[:, j]
    return out


def _advanced(z: np.ndarray, u: np.ndarray, model_of: np.ndarray, models: StepModels,
              h: float, lead: float, u_next: np.ndarray | None = None) -> np.ndarray:
    """[x1, x2] at t_j + lead (lead > 0: the outputs lead the inputs), exact for held inputs:
    Φ(f) z_{j+m} + Γ(f) u_{j+m} with lead = m·h + f. The record ends at t_{N−1} + h under the last
    input; samples whose t_j + lead lies beyond the last state it defines (t_{N−1} + f) are held at
    it (no extrapolation: the inputs beyond the record are unknown)."""
    n = len(z)
    m = int(math.floor(lead / h))
    f = lead - m * h
    out = np.zeros((n, 2))
    if n == 0:
        return out
    if f <= 1e-12 * h:  # a whole number of steps
        if m < n:
            out[: n - m] = z[m:][:, [0, 2]]
            out[n - m :] = z[-1, [0, 2]]
        else:
            out[:] = z[-1, [0, 2]]
        return out
    targets = np.arange(max(n - m, 0))
    _partials_into(out, targets, targets + m, model_of, models, f, h, z, u, u_next)
    last = n - 1 - m
    if last < 0:
        out[:] = z[-1, [0, 2]]
    else:
        out[last + 1 :] = out[last]
    return out


def _segments(p: QuarterCarParams, bounds: list[int], c1: np.ndarray, k1: np.ndarray) -> list[Segment]:
    """(start, stop, constants) per segment (``Coefficients.segment_values``' numbers)."""
    return [(bounds[j], bounds[j + 1], p.with_tire(float(c1[j]), float(k1[j]))) for j in range(len(c1))]


def _segment_of(bounds: list[int], sub: int = 1) -> np.ndarray:
    """The segment index of every (sub)step of a record with segments at ``bounds``."""
    return np.repeat(np.arange(len(bounds) - 1), np.diff(np.asarray(bounds)) * sub)


# --- the per-sample loop ---------------------------------------------------------------------------


def _loop(params: QuarterCarParams, dt: float, u: np.ndarray, bounds: list[int], c1: np.ndarray,
          k1: np.ndarray, terms: Terms, u_next: np.ndarray | None = None) -> np.ndarray:
    """[x1, x2] of the model with forces of the state (and a contact), step by exact step: the
    matrices and the laws as arrays for the compiled loop (model/compiled_loop.py), which runs it.

    Inputs linear to ``u_next`` (first-order hold): at least FIRST_ORDER_SUBSTEPS substeps, each
    under the mean of the linear input over it (second order in the substep: 1/16 of the error of
    one step at 4)."""
    from tire_start_ros.model import compiled_loop as cl  # numba is loaded by the first nonlinear run

    contact = terms.contact
    forces = terms.forces
    sub = max([1 if u_next is None else FIRST_ORDER_SUBSTEPS, *(int(f.substeps(params, dt)) for f in forces)])
    h = dt / sub
    n = len(u)
    delays = terms.delays
    keep = delays != (0.0, 0.0)

    # [Φ | Γ] of every step the loop takes: k·h/K (k = 1 .. K: the pieces of a step split at a
    # contact crossing, K the whole step) and h/2 (the midpoint predictor), per segment in contact
    # and for the flight model (no tire: c1 -> 0, k1 = 0, so there its w is v1 itself).
    K = 8 if contact is None else int(contact.fractions)
    flight = params.with_tire(1e-9, 0.0)
    steps = list(range(1, K + 1)) if contact is not None else [K]
    taus = [h * k / K for k in steps]
    if any(f.midpoint for f in forces):
        steps, taus = [*steps, K + 1], [*taus, 0.5 * h]
    rows = np.zeros((len(c1) + 1, K + 2, 4, 7))
    modes = batched_modal_forms(params, c1, k1) if len(c1) > BATCHED_FROM else None
    if modes is not None:  # every segment's steps at once
        rows[: len(c1), steps] = _step_rows(modes, taus)
        one_by_one = []
    else:
        one_by_one = [params.with_tire(float(a), float(b)) for a, b in zip(c1, k1, strict=True)]
        if len(one_by_one) + (contact is not None) > 2:
            prefetch_continuous([*one_by_one, flight] if contact is not None else one_by_one)
    # the flight model (no tire) at row len(c1)
    for m, q in [*enumerate(one_by_one), *([(len(c1), flight)] if contact is not None else [])]:
        for k, tau in zip(steps, taus, strict=True):
            rows[m, k] = np.hstack(discretize(q, tau))

    # The laws: kind and parameters, and how each enters the step (HELD_* at the (sub)step's
    # start, by channel; MIDPOINT: smooth ones at the mid-step state).
    def role(f: StateForce) -> int:
        if f.midpoint:
            return cl.MIDPOINT
        if f.channel == WHEEL:
            return cl.HELD_TIRE if f.through_tire else cl.HELD_WHEEL
        return cl.HELD_STRUT

    roles = np.array([role(f) for f in forces], dtype=np.int64)
    on_wheel = np.array([f.channel == WHEEL for f in forces], dtype=np.bool_)
    through_tire = np.array([bool(f.through_tire) for f in forces], dtype=np.bool_)
    forms = [f.compiled(params, h) for f in forces]
    if all(form is not None for form in forms):
        kernel = cl.run
        kinds = np.array([form[0] for form in forms], dtype=np.int64)
        pars = np.zeros((len(forces), max([1, *(len(form[1]) for form in forms)])))
        for j, form in enumerate(forms):
            pars[j, : len(form[1])] = form[1]
    else:  # a law in Python only: the same loop as plain Python
        kernel = cl.python_loop([f.law(params, h) if form is None else cl.law_of(form)
                                 for f, form in zip(forces, forms, strict=True)])
        kinds, pars = np.arange(len(forces), dtype=np.int64), np.zeros((len(forces), 1))

    out = np.empty((n, 2))
    n_kept = n * sub if keep else 0
    zs, us, flying = np.empty((n_kept, 4)), np.empty((n_kept, 3)), np.zeros(n_kept, dtype=np.bool_)
    if u_next is None:
        u_sub = np.repeat(np.asarray(u, dtype=float), sub, axis=0)
    else:  # the mean of the linear input over each substep
        frac = (np.arange(sub) + 0.5) / sub
        u_sub = (u[:, None, :] + (u_next - u)[:, None, :] * frac[None, :, None]).reshape(n * sub, 3)
    kernel(np.ascontiguousarray(u_sub), sub, np.asarray(bounds[:-1], dtype=np.int64), k1 / params.m1, c1,
           rows, K, contact is not None, 0.0 if contact is None else float(contact.static_load),
           kinds, pars, roles, on_wheel, through_tire, keep, out, zs, us, flying)
    if not keep:
        return out
    models = _of_modes(modes) if modes is not None else _of_constants(one_by_one)
    model_of = np.where(flying, len(c1), _segment_of(bounds, sub))  # the flight model last
    return _delayed_outputs(zs, us, model_of, _joined(models, _of_constants([flight])), h, delays)[::sub]


# --- the one entry -------------------------------------------------------------------------------


def simulate_record(params: QuarterCarParams, dt: float, inputs: np.ndarray, terms: Terms = NO_TERMS,
                    hold: str = ZERO_ORDER) -> np.ndarray:
    """Outputs (N, 2) = [x1, x2] at t_n = n·dt of the quarter car with ``terms``, from rest.

    ``inputs`` (N, 3) = [F, zr, Fa] held per sample (``hold`` ZERO_ORDER), linear from each
    sample to the next (FIRST_ORDER: exact on the linear path and its delay, substeps in the loop),
    or held over the half steps around each stamp (MIDPOINT: :func:`_as_held`); the terms' extra
    inputs are added to them first.
    """
    dt = float(dt)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    terms, hold = _as_held(dt, terms, hold)
    u = np.array(inputs, dtype=float)
    if u.ndim != 2 or u.shape[1] != 3:
        raise ValueError(f"inputs must have shape (N, 3) [force, road_height, actuator_force], got {u.shape}")
    n = len(u)
    for extra in terms.inputs:
        u[:, extra.channel] += extra.values
    coefficients = terms.coefficients or Coefficients((0,))
    delays = terms.delays
    u_next = _next_or_none(u, hold)
    bounds, c1, k1 = coefficients.segment_values(params, n)
    if terms.per_sample:
        y = _loop(params, dt, u, bounds, c1, k1, terms, u_next)
    else:
        C = EYE4 if delays != (0.0, 0.0) else C_OUT  # the delay needs the states
        forms = batched_modal_forms(params, c1, k1) if len(c1) > BATCHED_FROM else None
        if forms is not None:  # all segments at once
            y = _linear_batched(forms, params, bounds, c1, k1, dt, u, C, u_next)
            models = _of_modes(forms)
        else:  # few segments, or one not safe in modal form: one by one
            segments = _segments(params, bounds, c1, k1)
            y = _linear(segments, dt, u, C, u_next)
            models = _of_constants([q for _, _, q in segments])
        if delays != (0.0, 0.0):
            y = _delayed_outputs(y, u, _segment_of(bounds), models, dt, delays, u_next)
    for t in terms.outputs:
        if isinstance(t, OutputScale):
            y[:, t.output] = t.gain * y[:, t.output] + t.offset
    return y
