"""The diagnosis (contract §5): how far the seed's model is from measurements, which effect explains
it, and the gain on data the fit never saw.

The steps, each its own module, called in order by :func:`diagnose` (``run.py``):

1. :mod:`.prepare`: check the data, split fit and validation parts, decimate.
2. :mod:`.fit`: recalibrate the six constants (with one offset per output); fit every candidate
   effect jointly with them; Jacobian uncertainties.
3. :mod:`.score`: the baseline (nominal constants, pure simulation) and every fitted model on the
   validation data: fit %, Ljung–Box whiteness, input–residual cross-correlation with the 99 %
   bound, BIC with effective sample sizes, the candidates' signatures.
4. :mod:`.choose`: the cause (a named effect, ``parameter_mismatch`` or ``none``) and the ranking.

The answer is a :class:`Diagnosis` of typed objects (:mod:`.result`) that hold numbers; its
``to_json()`` is the ``--json`` document.
"""

from tire_start_ros.analysis.diagnosis.prepare import DiagnoseError
from tire_start_ros.analysis.diagnosis.result import Diagnosis
from tire_start_ros.analysis.diagnosis.run import diagnose

__all__ = ["DiagnoseError", "Diagnosis", "diagnose"]
