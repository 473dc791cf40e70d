"""The error types of the pipeline, and the record a stage keeps of bad input.

Every reader raises :class:`InputError` naming the file (``source``), where in
it (``location``: an XML element path, a sheet row, a column) and why
(``reason``), and, when known, the run it belongs to (``trial_id``). Stages
catch it per file or per row and turn it into a row of ``rejected.parquet``
so that one bad file never stops the rest.

An output that cannot be written (disk full, no permission) is the other kind,
:class:`pipeline.tables.WriteError`: never a rejection of an input, the
command stops with exit status 3 and the tables written before stay intact
(every write is atomic).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass


class InputError(ValueError):
    """Bad input: names the source file, the location inside it and the reason."""

    def __init__(self, source: str, location: str, reason: str, trial_id: str | None = None):
        self.source = str(source)
        self.location = str(location)
        self.reason = str(reason)
        self.trial_id = trial_id
        where = f"{self.source}: {self.location}" if self.location else self.source
        super().__init__(f"{where}: {self.reason}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.source, self.location, self.reason, self.trial_id))


def did_you_mean(value, options, cutoff: float = 0.6) -> str:
    """``"; did you mean 'x'?"`` for the option nearest ``value``, or ``""`` (for messages about unknown names)."""
    near = difflib.get_close_matches(str(value), [str(o) for o in options], n=1, cutoff=cutoff)
    return f"; did you mean '{near[0]}'?" if near else ""


@dataclass(frozen=True)
class Rejection:
    """One row of ``rejected.parquet``: what was not used, and why (``trial_id``: the run, when known)."""

    source: str
    location: str
    stage: str
    reason: str
    trial_id: str = ""

    @classmethod
    def from_error(cls, err: InputError, stage: str) -> "Rejection":
        return cls(err.source, err.location, stage, err.reason, err.trial_id or "")
