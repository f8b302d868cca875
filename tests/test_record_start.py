"""A record that does not start at rest: a drive logged from its middle. A known gap, kept here.

Every fit window is simulated from rest, and the first is counted from its first sample (the
generator's records start at rest, and a flat spot and a cold tire are strongest there), so the
start's transient is a model error an effect can absorb: the generator's clean record cut 5 s
into its drive is named `flat_spot`, and an outside friction record (s08) chose held inputs with
a sensor delay of minus half a sample. Tried in session 20 and not landed: projecting the unknown
initial state out of the first window (the nominal model's free response, four nuisance
parameters) made both right, but one bump-stop sweep record then fitted its stop worse (x2 98.24
against 99.09 %) and gained a `damper_asymmetry` (docs/diagnose_outside_sim.md, session 20).
"""

from __future__ import annotations

import pytest

from tire_start_ros.analysis.diagnosis import diagnose
from tire_start_ros.config.params_file import load_model_params
from tire_start_ros.testing import synth

NORMAL = load_model_params("normal")


@pytest.mark.xfail(strict=True, reason="known gap: the fit takes the car at rest at a record's first "
                   "sample; a clean record cut from the middle of a drive is named flat_spot")
def test_a_clean_record_cut_from_the_middle_of_a_drive_is_none():
    d = synth.generate("none", 0.0, 2, 30.0, 200.0, NORMAL).data
    cut = d.slice(int(round(5.0 / d.dt)), d.n)
    result = diagnose(cut, NORMAL)
    assert result.cause == "none", (result.cause, result.causes)
