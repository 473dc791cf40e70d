"""Lumped-parameter vehicle, seat and occupant dynamics (thesis Chapters 3, 6, 7; Appendices D, E).

- :mod:`.assembly`: bodies, points, spring-damper connections -> M, C, K and input matrices
  (coordinate and sign conventions are documented there).
- :mod:`.models`: the thesis's models built from ``params/thesis.toml``.
- :mod:`.response`: natural and damped modes, frequency responses, transmissibilities,
  exact time responses to pad displacement histories.
- :mod:`.friction`: Coulomb friction (Jenkins elements) integrated in the time domain, and its
  describing function.
- :mod:`.compare`: our numbers next to the thesis's (``reports/model_vs_thesis.*``).
- :mod:`.cli`: ``models``, ``modes``, ``frf``, ``model-report`` subcommands.
"""

from .assembly import (Angle, Assembled, Body, Connection, Junction, ModelSpec, Point, assemble,
                       pad_kinematics)
from .friction import (JenkinsElement, describing_stiffness, describing_stiffness_slope, jenkins_sine_response,
                       jenkins_time_response)
from .models import MODELS, build_model, solve_roll_inertia
from .response import (damped_modes, frf, natural_modes, parse_frequency_range, time_response,
                       transmissibility)

__all__ = ["Angle", "Assembled", "Body", "Connection", "Junction", "ModelSpec", "Point", "assemble",
           "pad_kinematics", "JenkinsElement", "describing_stiffness", "describing_stiffness_slope",
           "jenkins_sine_response", "jenkins_time_response", "MODELS", "build_model", "solve_roll_inertia", "damped_modes", "frf",
           "natural_modes", "parse_frequency_range", "time_response", "transmissibility"]
