"""The thesis's published numbers the pipeline compares with, shipped as package data.

Every file is listed in ``SOURCES.toml`` (next to this module) with the thesis
table or figure it was transcribed from; :func:`sources` returns that list.
Most files live in this package; a number the package already carries
elsewhere is not copied a second time, and its entry names the package that
holds it (``participants.csv`` in :mod:`pipeline.simulate`, the models'
natural frequencies and the car's measured resonances in
``pipeline/dynamics/params/thesis_reference.toml``).

Nothing here reads outside the installed package.
"""

from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources
from pathlib import Path

import pandas as pd

__all__ = ["sources", "path", "name", "read_csv", "read_toml", "natural_frequencies", "measured_resonances"]

_PACKAGE = "pipeline.reference"


@lru_cache(maxsize=1)
def sources() -> dict[str, dict]:
    """``{file name: entry}`` from ``SOURCES.toml``: ``source`` (thesis table), ``title``, ``columns``, ``used_by``."""
    return tomllib.loads(resources.files(_PACKAGE).joinpath("SOURCES.toml").read_text(encoding="utf-8"))["files"]


def _locate(file: str) -> tuple[str, str]:
    try:
        entry = sources()[file]
    except KeyError:
        raise KeyError(f"no reference file {file!r}; known: {', '.join(sorted(sources()))}") from None
    return entry.get("package", _PACKAGE), entry.get("path", file)


def path(file: str) -> Path:
    """The installed path of the reference file ``file`` (a name listed in ``SOURCES.toml``)."""
    package, rel = _locate(file)
    return Path(str(resources.files(package).joinpath(rel)))


def name(file: str) -> str:
    """The package-relative name of ``file`` for provenance, e.g. ``pipeline/reference/<file>``."""
    package, rel = _locate(file)
    return "/".join([*package.split("."), rel])


def read_csv(file: str) -> pd.DataFrame:
    """A reference CSV as a data frame."""
    return pd.read_csv(path(file))


def read_toml(file: str) -> dict:
    """A reference TOML file as a dict."""
    return tomllib.loads(path(file).read_text(encoding="utf-8"))


def natural_frequencies() -> pd.DataFrame:
    """The thesis's natural frequencies of its models (Table 3.3 and sections 3.4.1, 6.2-6.3)."""
    return pd.DataFrame(read_toml("thesis_reference.toml")["natural_frequencies"])


def measured_resonances() -> pd.DataFrame:
    """The car's measured resonances on the rig (Figures 3.13-3.23, 7.2, 7.3)."""
    return pd.DataFrame(read_toml("thesis_reference.toml")["measured_resonances"])
