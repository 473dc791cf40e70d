"""An independent reference car for testing the discrepancy workflow on physics it was not built from.

Its own mass, stiffness and damping matrices (:mod:`.car`), written from the physics; hidden
effects in several structural variants per class with documented ranges (:mod:`.variants`);
Coulomb strut friction integrated in the time domain (:mod:`.timedomain`); measured tables with
the rig protocol, artefacts and noise (:mod:`.tables`).  Imports nothing from ``pipeline``.

Typical use::

    cases = draw_suite(40, seed=1)
    table = measured_table(cases[0])          # pandas DataFrame, the ETL's columns
    truth = describe(cases[0])                # JSON-serialisable hidden truth
"""

from .car import (CORNERS, MODES, SEAT_XY, Hidden, Model, RigidMass, build_model, frequency_response,
                  pad_quantity, paths_from_motion, resolve_path)
from .tables import input_amplitude_mm, measured_table, pad_amplitude_m, truth_frequency_response
from .timedomain import FRICTION_V0, SineRuns, describing_function_response, sine_runs
from .variants import (ALL_MODES, ARTEFACT_RANGES, ARTEFACTS, CLASSES, DEFAULT_PATHS, DRIFT_AXLES,
                       FREQUENCIES, RANGES, VARIANTS, VISIBLE_X_NOISE, Case, Range, artefact_log_gain,
                       describe, draw_case, draw_suite, effect_label, effect_sizes)

__all__ = ["CORNERS", "MODES", "SEAT_XY", "Hidden", "Model", "RigidMass", "build_model",
           "frequency_response", "pad_quantity", "paths_from_motion", "resolve_path",
           "input_amplitude_mm", "measured_table", "pad_amplitude_m", "truth_frequency_response",
           "FRICTION_V0", "SineRuns", "describing_function_response", "sine_runs",
           "ALL_MODES", "ARTEFACT_RANGES", "ARTEFACTS", "CLASSES", "DEFAULT_PATHS", "DRIFT_AXLES",
           "FREQUENCIES", "RANGES", "VARIANTS", "VISIBLE_X_NOISE", "Case", "Range", "artefact_log_gain",
           "describe", "draw_case", "draw_suite", "effect_label", "effect_sizes"]
