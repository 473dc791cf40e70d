"""Shared fixtures: a small simulated study written by the tests themselves."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from pipeline.simulate.toy import write_toy_study


@pytest.fixture(scope="session")
def toy_raw(tmp_path_factory) -> Path:
    """A small raw study (2 participants, toy physics with closed-form answers). Read only."""
    raw = tmp_path_factory.mktemp("toy") / "raw"
    write_toy_study(raw, participants=2, seed=7,
                    frequencies={"heave": (2.0, 6.0), "pitch": (3.0,), "roll": (4.0,)},
                    characterisation_hz=(1.0, 2.5, 5.0, 10.0))
    return raw


@pytest.fixture
def toy_copy(toy_raw, tmp_path) -> Path:
    """A writable copy of the toy study, for tests that add bad files."""
    dst = tmp_path / "raw"
    shutil.copytree(toy_raw, dst)
    return dst


def hash_folder(root: Path) -> str:
    """One digest of every file's path and bytes below ``root`` (raw data must stay as it was)."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(root).as_posix().encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="session")
def folder_hash():
    """:func:`hash_folder`, for tests that check that nothing was written into a raw folder."""
    return hash_folder
