"""Does the record start with the car at rest? Asked once, of the nominal model, before any fit.

Every model of the diagnosis is simulated from rest at the record's first sample. The generator's
records start so (the car stands for the drive's first seconds), and a bag started before the
drive does too; a bag started in the middle of a drive does not, and its start then holds the free
response of a state nobody measured: a decaying transient an effect can absorb (a clean record
cut 5 s into its drive was named ``flat_spot``).

The test: over the first ``3 × burn-in`` samples, fit the nominal model's free response (its four
initial states, and an offset) to the residual of its simulation from rest. When, on some output,
that removes at least ``NOT_AT_REST_SHARE`` of the mean-square error over the first burn-in, the
start's error is a decaying free response, and the record is taken as not at rest: its first
burn-in is simulated but not counted (:func:`..prepare.fit_windows`, and the validation part of a
separate validation record likewise). A missed call leaves the record as before; a wrong one only
drops the first burn-in from the fit's count.

Measured on the generator's records (60 s, 200 Hz, 17 effects × six seeds, at rest): none of the
102 triggered; the share removed at most 0.58 (a flat spot, whose dip at standstill fades with the
drive's start), 0.56 (an asymmetric damper's settling of the body as the drive begins; an unmeasured
road), 0.55 / 0.51 (an input or sensor gain) and at most 0.34 for the rest. Cut 20 s into their
drive, 35 of 51 triggered; the misses are records whose nominal model is far from the car's
(a parameter mismatch, friction, a bump stop, a gain), where the free response cannot fit.
ASSUMPTION: the nominal model's modes are close enough to the car's that its free response fits
the car's (the slow body mode dominates a start's transient).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tire_start_ros.analysis.dataset import Dataset
from tire_start_ros.model.params import QuarterCarParams
from tire_start_ros.model.simulator import simulate_record
from tire_start_ros.model.state_space import state_matrices, zoh_discretize

NOT_AT_REST_SHARE = 0.9  # of the first burn-in's mean-square error, removed by a free initial state
SPAN_BURN_INS = 3  # the free response is fitted over this many burn-ins from the start


@dataclass(frozen=True)
class StartTest:
    """The share of the first burn-in's error the free response removes, per output."""

    shares: dict[str, float]
    burn_in: int  # samples

    @property
    def at_rest(self) -> bool:
        return not any(s >= NOT_AT_REST_SHARE for s in self.shares.values())

    def note(self, what: str, dt: float) -> str:
        worst = max(self.shares, key=self.shares.__getitem__)
        return (f"{what}: the record does not start at rest (a free initial state of the nominal "
                f"model removes {self.shares[worst]:.0%} of {worst}'s error over the first "
                f"{self.burn_in * dt:.1f} s): those {self.burn_in} samples are simulated, not counted")


def start_test(data: Dataset, params: QuarterCarParams, outputs: list[str], burn_in: int) -> StartTest | None:
    """The test above on ``data`` (decimated); None when the record is shorter than two burn-ins."""
    n = min(data.n, SPAN_BURN_INS * burn_in)
    if burn_in < 1 or n < 2 * burn_in:
        return None
    y = simulate_record(params, data.dt, data.inputs[:n], hold=data.hold)
    A, B, C = state_matrices(params)
    phi, _ = zoh_discretize(A, B, data.dt)
    free = np.empty((n, 2, 4))  # output j's response at sample k to a unit initial state i
    state = np.eye(4)
    for k in range(n):
        free[k] = C @ state
        state = phi @ state
    shares = {}
    for j, name in enumerate(("x1", "x2")):
        if name not in outputs:
            continue
        e = np.asarray(getattr(data, name), float)[:n] - y[:, j]
        at_rest = np.mean((e[:burn_in] - np.mean(e[burn_in:])) ** 2)
        basis = np.column_stack([free[:, j, :], np.ones(n)])
        coef, *_ = np.linalg.lstsq(basis, e, rcond=None)
        freed = np.mean((e - basis @ coef)[:burn_in] ** 2)
        shares[name] = float(1.0 - freed / at_rest) if at_rest > 0 else 0.0
    return StartTest(shares, burn_in)
