"""The Findings show summary.json's and effects.json's numbers, each linked to its table: no second computation.

The check reads every number back from the rendered HTML (its ``data-source`` key) and compares the text
with the value in the JSON it names, formatted as shown; and the summary's new entries against the tables
they are read from (the contour's largest departure is the row of largest |departure_log10|; Stevens'
exponent the mean over people of each person's mean exponent).
"""

from __future__ import annotations

import math
import re

import numpy as np

from pipeline.report.findings import findings_html, lookup

EFFECTS = {"verdict": "powertrain mount found", "baseline_gap": {"gap": 0.2, "ratio": 12.34},
           "final_gap": {"gap": 0.02, "ratio": 1.21},
           "steps": [{"effect": "powertrain", "partial": True, "remaining": ["heave seat/floor 8-12 Hz"]}]}
FIGURES = {"dci_by_frequency.png": '<figure id="fig-dci">x</figure>', "other.png": "<figure>y</figure>"}


def rendered(summ, effects=EFFECTS):
    return "".join(findings_html(summ, effects, FIGURES))


def test_every_number_is_the_one_in_the_json_it_names(synthetic_tables):
    summ = synthetic_tables["summary"]
    page = rendered(summ)
    found = re.findall(r'<a class="finding" href="#table-([a-z_]+)" data-source="([a-z.]+json):([^"]+)" '
                       r'data-digits="(-?\d+)">([^<]*)</a>', page)
    assert len(found) >= 3 * 11 + 2 + 6, len(found)
    for table, doc, path, digits, text in found:
        value = lookup(summ if doc == "summary.json" else EFFECTS, path)
        assert value is not None, path
        d = int(digits)
        expected = str(value) if isinstance(value, int) else (f"{value:.{d}f}" if d >= 0 else f"{value:g}")
        assert text == expected, (path, text, expected)
        assert table in {"dci_by_frequency", "mixed_effects_fixed", "power_law", "contours", "ratings", "rejected",
                         "effects"}
    for mode in ("heave", "pitch", "roll"):
        assert f'<th scope="row">{mode}</th>' in page
    assert "powertrain" in page and "heave seat/floor 8-12 Hz" in page
    assert page.index('id="fig-dci"') > 0 and "other.png" not in page and "<figure>y" not in page


def test_the_summary_entries_are_read_from_their_tables(synthetic_tables):
    summ, power, contours = synthetic_tables["summary"], synthetic_tables["power_law"], synthetic_tables["contours"]
    for mode in ("heave", "pitch", "roll"):
        st = summ["modes"][mode]["stevens_exponent"]
        people = power[(power["mode"] == mode) & (power["participant"] != "ALL")].groupby("participant")["exponent_n"].mean()
        assert st["n_participants"] == len(people) == 4
        assert math.isclose(st["mean"], float(np.mean(people)), rel_tol=1e-12)
        assert math.isclose(st["sd"], float(np.std(people, ddof=1)), rel_tol=1e-12)
        assert (st["min"], st["max"]) == (float(people.min()), float(people.max()))
        cv = summ["modes"][mode]["contour_vs_iso"]
        c = contours[(contours["mode"] == mode) & (contours["rating_level"] == 3.0)].dropna(subset=["departure_log10"])
        worst = c.loc[c["departure_log10"].abs().idxmax()]
        assert (cv["largest_departure_hz"], cv["largest_departure_log10"]) == (worst["frequency_hz"], worst["departure_log10"])
        # departure_log10 is the log ratio of the two normalised curves the contours table holds
        np.testing.assert_allclose(c["departure_log10"], np.log10(c["contour_normalised"] / c["iso_inverse_normalised"]))
        assert cv["reference_hz"] == float(c["reference_hz"].iloc[0])
        assert c.loc[c["frequency_hz"] == cv["reference_hz"], "departure_log10"].abs().max() < 1e-12  # 0 there


def test_without_a_summary_or_a_discrepancy_run_it_says_so():
    page = rendered(None, None)
    assert "No findings: summary.json is missing" in page and "Model against measurement: not run" in page
