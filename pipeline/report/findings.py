"""The report's Findings: the study's answers, read from ``summary.json`` and ``effects.json``, no second computation.

Per mode: the most sensitive frequency (the highest mean rating at the
summary's fixed seat acceleration), the pooled slope of rating on log10 seat
RMS with its 95 % interval (rating points per decade), Stevens' exponent over
people, and where the rating-3 equal-discomfort contour departs most from the
inverse ISO 2631-1 weighting; then the discrepancy verdict and the counts.

Every number is rendered by :func:`number`: a link to the table it came from
(``#table-<name>`` in the report's Tables section) carrying ``data-source``,
the dotted key in ``summary.json`` or ``effects.json`` whose value it shows,
so that a test can check each one against those files.
"""

from __future__ import annotations

from typing import Any, Mapping

from pipeline.report.html import esc

__all__ = ["lookup", "number", "findings_html", "FINDINGS_FIGURES"]

#: the figures that carry the findings, shown inline in the Findings section (in this order)
FINDINGS_FIGURES = ("dci_by_frequency.png", "contours_vs_iso.png", "fixed_effects_slope.png", "gap_by_path.png")


def lookup(doc: Mapping, path: str) -> Any:
    """The value at a dotted ``path`` (``modes.heave.pooled_slope.estimate``; list items by index)."""
    cur: Any = doc
    for part in path.split("."):
        cur = cur[int(part)] if isinstance(cur, list) else cur[part]
    return cur


def _text(value: Any, digits: int) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}" if digits >= 0 else f"{value:g}"
    return str(value)


def number(doc: Mapping, doc_name: str, path: str, table: str, digits: int = 2) -> str:
    """``<a class="finding" href="#table-TABLE" data-source="DOC:PATH">text</a>``; digits < 0: ``%g``."""
    try:
        value = lookup(doc, path)
    except (KeyError, IndexError, TypeError, ValueError):
        value = None
    return (f'<a class="finding" href="#table-{esc(table)}" data-source="{esc(doc_name)}:{esc(path)}" '
            f'data-digits="{digits}">{esc(_text(value, digits))}</a>')


def _mode_row(summ: Mapping, mode: str) -> str:
    def n(path: str, table: str, digits: int = 2) -> str:
        return number(summ, "summary.json", f"modes.{mode}.{path}", table, digits)

    m = summ["modes"][mode]
    ms, ps = m.get("most_sensitive") or {}, m.get("pooled_slope") or {}
    st, cv = m.get("stevens_exponent") or {}, m.get("contour_vs_iso") or {}
    sensitive = (f"{n('most_sensitive.frequency_hz', 'dci_by_frequency', -1)} Hz "
                 f"<span class=\"sub\">(mean rating {n('most_sensitive.mean_rating', 'dci_by_frequency')} at "
                 f"{n('most_sensitive.seat_rms_ms2', 'dci_by_frequency', -1)} m/s&sup2;)</span>"
                 if ms.get("frequency_hz") is not None else "n/a")
    slope = (f"{n('pooled_slope.estimate', 'mixed_effects_fixed')} "
             f"<span class=\"sub\">({n('pooled_slope.ci_low', 'mixed_effects_fixed')} to "
             f"{n('pooled_slope.ci_high', 'mixed_effects_fixed')})</span>"
             if ps.get("estimate") is not None else "n/a")
    stevens = (f"{n('stevens_exponent.mean', 'power_law')} &plusmn; {n('stevens_exponent.sd', 'power_law')} "
               f"<span class=\"sub\">({n('stevens_exponent.min', 'power_law')} to "
               f"{n('stevens_exponent.max', 'power_law')}, {n('stevens_exponent.n_participants', 'power_law')} "
               "people)</span>" if st.get("mean") is not None else "n/a")
    if cv.get("largest_departure_hz") is not None:
        dep = cv["largest_departure_log10"]
        way = "less" if dep > 0 else "more"
        contour = (f"largest at {n('contour_vs_iso.largest_departure_hz', 'contours', -1)} Hz: "
                   f"{n('contour_vs_iso.largest_departure_log10', 'contours')} log10 "
                   f"<span class=\"sub\">(people {way} sensitive there than {esc(cv.get('iso_weighting') or 'ISO')} "
                   f"says; shape RMS {n('contour_vs_iso.shape_rms_log10', 'contours')})</span>")
    else:
        contour = "n/a"
    return (f'<tr><th scope="row">{esc(mode)}</th><td>{sensitive}</td><td>{slope}</td><td>{stevens}</td>'
            f"<td>{contour}</td></tr>")


def _verdict(effects: Mapping | None) -> str:
    if effects is None:
        return '<p class="note">Model against measurement: not run (no characterisation runs, or the stage skipped).</p>'

    def n(path: str, digits: int = 1) -> str:
        return number(effects, "effects.json", path, "effects", digits)

    named = [st["effect"] for st in effects.get("steps", []) if st.get("kind") != "artefact"]
    artefacts = [st["effect"] for st in effects.get("steps", []) if st.get("kind") == "artefact"]
    partial = [st for st in effects.get("steps", []) if st.get("partial")]
    where = sorted({w for st in partial for w in st.get("remaining", [])[:3]})
    parts = [f"<strong>Model against measurement</strong> (integrated 10-DOF model, characterisation runs): "
             f"{esc(effects.get('verdict', ''))}. Gap {n('baseline_gap.ratio')}&times; noise before, "
             f"{n('final_gap.ratio')}&times; after"]
    if named:
        parts.append(f"; effects named: {esc(', '.join(named))}")
    if artefacts:
        parts.append(f"; measurement artefacts (not the vehicle): {esc(', '.join(artefacts))}")
    if where:
        parts.append(f"; still unexplained: {esc(', '.join(where))}")
    return f'<p class="verdict">{"".join(parts)}.</p>'


def _counts(summ: Mapping) -> str:
    def n(key: str) -> str:
        return number(summ, "summary.json", f"counts.{key}", "ratings", -1)

    c = summ.get("counts") or {}
    rejected = (f", {number(summ, 'summary.json', 'counts.rejected', 'rejected', -1)} inputs rejected and "
                f"{number(summ, 'summary.json', 'counts.reported', 'rejected', -1)} reported (see Counts)"
                if "rejected" in c else "")
    return (f'<p class="counts">{n("participants")} participants, {n("ratings")} ratings, {n("recorded")} recorded '
            f'and {n("missing")} not recorded{rejected}.</p>')


def findings_html(summ: Mapping | None, effects: Mapping | None, figures: Mapping[str, str]) -> list[str]:
    """The Findings section's parts: the per-mode table, the verdict, the counts, the key figures
    (``figures``: file name -> that figure's HTML, as drawn for the Figures section)."""
    if not summ or not summ.get("modes"):
        parts = ['<p class="note">No findings: summary.json is missing or has no mode (the statistics stage '
                 "did not run, or no rating was read).</p>"]
    else:
        head = ("<thead><tr><th>mode</th><th>most sensitive frequency</th><th>pooled slope, rating points per "
                "decade of seat RMS (95 % interval)</th><th>Stevens' exponent n, mean &plusmn; SD over people "
                "(range)</th><th>rating-3 contour against the inverse ISO weighting</th></tr></thead>")
        rows = "".join(_mode_row(summ, mode) for mode in summ["modes"])
        parts = [f'<div class="scroll"><table class="findings">{head}<tbody>{rows}</tbody></table></div>']
    parts.append(_verdict(effects))
    if summ:
        parts.append(_counts(summ))
    shown = [figures[f] for f in FINDINGS_FIGURES if f in figures]
    if shown:
        parts.append('<div class="figure-grid">' + "".join(shown) + "</div>")
    return parts
