"""The stage registry is the one map of the data flow: the command line and the Makefile follow it."""

from __future__ import annotations

import re
from pathlib import Path

from pipeline.__main__ import build_parser
from pipeline.stages.registry import SETTINGS, STAGES, StageContext

MAKEFILE = Path(__file__).resolve().parents[2] / "Makefile"
HELPERS = {"install", "raw", "p20"}  # Makefile targets that are not stages


def makefile_targets() -> dict[str, tuple[list[str], str]]:
    """target -> (prerequisites, recipe text) for the simple `name: deps` rules of the Makefile."""
    text = MAKEFILE.read_text()
    rules = {}
    for m in re.finditer(r"^([a-z][a-z0-9-]*):([^=\n]*)\n((?:\t.*\n?)*)", text, re.M):
        rules[m.group(1)] = (m.group(2).split(), m.group(3))
    return rules


def test_every_stage_declares_its_contract():
    names = [s.name for s in STAGES]
    assert len(set(names)) == len(names)
    fields = set(StageContext.__dataclass_fields__)
    for s in STAGES:
        assert s.help and s.outputs, s.name
        assert all(p.split(":", 1)[0] in ("raw", "out", "reports") for p in (*s.inputs, *s.outputs)), s.name
        assert not any(p.startswith("raw:") for p in s.outputs), f"{s.name} writes into the raw folder"
        assert set(s.settings) <= set(SETTINGS) and set(s.settings) <= fields, s.name


def test_stages_are_in_flow_order():
    seen = set()
    for s in STAGES:
        assert set(s.producers()) <= seen, f"{s.name} reads from a later stage: {set(s.producers()) - seen}"
        seen.add(s.name)


def test_makefile_targets_follow_the_registry():
    rules = makefile_targets()
    graph = {t: [d for d in deps if d not in HELPERS] for t, (deps, _) in rules.items()}

    def reachable(t, acc=None):
        acc = set() if acc is None else acc
        for d in graph.get(t, []):
            if d not in acc:
                acc.add(d)
                reachable(d, acc)
        return acc

    for s in STAGES:
        assert s.name in rules, f"Makefile has no target for stage {s.name}"
        deps, recipe = rules[s.name]
        assert f"-m pipeline {s.name}" in recipe, f"target {s.name} does not run `pipeline {s.name}`"
        assert ("$(JOBS_ARG)" in recipe) == ("jobs" in s.settings), f"target {s.name}: --jobs iff the stage takes it"
        stage_deps = [d for d in deps if d not in HELPERS]
        assert set(stage_deps) <= set(s.producers()), f"{s.name}: edges not in the registry {set(stage_deps) - set(s.producers())}"
        missing = set(s.producers()) - reachable(s.name)
        assert not missing, f"Makefile target {s.name} does not depend on {missing}"
        if any(p.startswith("raw:") for p in s.inputs):
            assert "raw" in deps or reachable(s.name) & {x.name for x in STAGES if "raw" in rules[x.name][0]}
    all_deps = rules["all"][0]
    assert [d for d in all_deps if d not in HELPERS] == [s.name for s in STAGES]


def test_command_line_has_a_subcommand_per_stage_with_its_settings():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for s in STAGES:
        p = sub.choices[s.name]
        flags = {o for a in p._actions for o in a.option_strings}
        for setting in s.settings:
            assert f"--{setting.replace('_', '-')}" in flags, (s.name, setting)
        assert {"--raw", "--out", "--reports"} <= flags
    all_flags = {o for a in sub.choices["all"]._actions for o in a.option_strings}
    assert {f"--{x.replace('_', '-')}" for s in STAGES for x in s.settings} <= all_flags


def test_readme_shows_the_registry():
    from pipeline.stages.registry import markdown_rows

    readme = (MAKEFILE.parent / "README.md").read_text()
    start = readme.index("<!-- registry:start")
    block = readme[readme.index("\n", start) + 1:readme.index("<!-- registry:end -->")]
    assert block.strip().splitlines() == markdown_rows(), "README's registry table is stale: regenerate it"


def test_statistics_outputs_are_the_stages_tables():
    from pipeline.stages import report, statistics
    from pipeline.stages.registry import _STATS_TABLES

    assert _STATS_TABLES == statistics.TABLES
    assert set(statistics.TABLES) <= set(report.TABLES)  # the report reads every one
