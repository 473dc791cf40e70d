"""The discrepancy workflow: where model and measurement disagree, which missing effect explains it.

- :mod:`.gap`: the gap (RMS of ln(|H_measured|/|H_model|)) overall and per
  path, band, amplitude; peak errors; the measurement-noise estimate.
- :mod:`.fingerprints`: residual above noise per (path, band) and what it
  looks like (missing / shifted resonance, level, amplitude dependence,
  seat-only or body paths).
- :mod:`.candidates`: the candidate effects (augmentations of the integrated
  10-DOF model) and the baseline's uncertain parameters.
- :mod:`.evaluate`: the augmented model's transmissibility at the measured
  points (one batched frequency-domain solve; friction by harmonic balance).
- :mod:`.select`: fitting, the decision rule, the iteration.
- :mod:`.report`, :mod:`.cli`: effects.json, tables, figures, verdict;
  ``python -m pipeline discrepancy``.

Test data (template-made tables, the independent reference car, the
hidden-effect suite) live with the tests (``tests/discrepancy/``), not here.
"""

from .candidates import Context, candidate_library
from .select import Settings, run

__all__ = ["Context", "candidate_library", "Settings", "run"]
