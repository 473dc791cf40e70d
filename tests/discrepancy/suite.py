"""Running the workflow on a suite of hidden-effect cases and scoring it (test and bench support)."""

from __future__ import annotations

import numpy as np
import pandas as pd

def run_case(case: dict, n_bootstrap: int = 9) -> dict:
    """Run the workflow on one suite case: truth, named effect, gap ratios, runtime."""
    import time

    from pipeline.discrepancy.select import Settings, run

    from .synthetic import case_table

    t0 = time.perf_counter()
    tab = case_table(case)
    t1 = time.perf_counter()
    try:
        res = run(tab, "ballast:51", Settings(n_bootstrap=n_bootstrap, seed=case["seed"] % 1000))
    except Exception as e:  # counted, never hidden: the confusion matrix has an 'error' column
        return {"truth": case["truth"], "values": list(case["values"]), "named": "error", "all": [],
                "verdict": f"error: {e}", "baseline_ratio": float("nan"), "ratio_after_first": float("nan"),
                "final_ratio": float("nan"), "generate_s": t1 - t0, "run_s": time.perf_counter() - t1}
    # strict: every name the workflow gives counts (a spurious extra one is a wrong answer)
    named = " + ".join(res["effects"]) if res["effects"] else \
        ("none" if res["final_fingerprint"]["consistent_with_noise"] else "unexplained")
    first = res["steps"][0]["gap_after"]["ratio"] if res["steps"] else res["baseline_gap"]["ratio"]
    return {"truth": case["truth"], "values": list(case["values"]), "named": named, "all": res["effects"],
            "verdict": res["verdict"], "baseline_ratio": res["baseline_gap"]["ratio"],
            "ratio_after_first": first, "final_ratio": res["final_gap"]["ratio"],
            "generate_s": t1 - t0, "run_s": time.perf_counter() - t1}


def run_suite(cases, jobs: int = 2, n_bootstrap: int = 9) -> list[dict]:
    from functools import partial

    from pipeline.parallel import map_items

    return list(map_items(partial(run_case, n_bootstrap=n_bootstrap), cases, jobs=jobs, desc="hidden-effect cases"))


def confusion(results: list[dict]) -> dict:
    """Confusion matrix (truth x named) and the headline rates."""
    truths = sorted({r["truth"] for r in results})
    names = sorted({r["named"] for r in results} | {"none", "unexplained"})
    M = pd.DataFrame(0, index=truths, columns=names)
    for r in results:
        M.loc[r["truth"], r["named"]] += 1
    eff = [r for r in results if r["truth"] not in ("none", "negative_control")]
    nul = [r for r in results if r["truth"] == "none"]
    neg = [r for r in results if r["truth"] == "negative_control"]
    ok = [r for r in eff if r["named"] == r["truth"]]
    return {"matrix": M,
            "correct_rate": len(ok) / len(eff) if eff else float("nan"),
            "null_none_rate": sum(r["named"] == "none" for r in nul) / len(nul) if nul else float("nan"),
            "negative_not_named_rate": (sum(r["named"] in ("none", "unexplained") for r in neg) / len(neg)
                                        if neg else float("nan")),
            "gap_ratio_after_fix_max": max((r["final_ratio"] for r in ok), default=float("nan")),
            "gap_ratio_after_first_max": max((r["ratio_after_first"] for r in ok), default=float("nan")),
            "gap_within_1p5_rate": (sum(r["final_ratio"] <= 1.5 for r in ok) / len(ok)) if ok else float("nan")}


def confusion_text(results: list[dict]) -> str:
    c = confusion(results)
    M = c["matrix"].copy()
    M.columns = [s.replace("parameter:", "p:") for s in M.columns]
    M.index = [s.replace("parameter:", "p:") for s in M.index]
    lines = ["confusion matrix (rows: hidden truth, columns: first named effect)", M.to_string(),
             f"correct name: {c['correct_rate']:.1%} of effect cases (target >= 90%)",
             f"'none' on nulls: {c['null_none_rate']:.1%} (target >= 95%)",
             f"negative controls not given a name: {c['negative_not_named_rate']:.1%}",
             f"gap after fix / noise, correctly named cases: max {c['gap_ratio_after_fix_max']:.2f} "
             f"(within 1.5: {c['gap_within_1p5_rate']:.1%}; target 1.5)"]
    wrong = [r for r in results if r["named"] != r["truth"] and not
             (r["truth"] == "negative_control" and r["named"] in ("none", "unexplained"))]
    for r in wrong:
        lines.append(f"  miss: truth {r['truth']} {np.round(r['values'], 4).tolist()} -> {r['verdict']}")
    for r in results:
        if r["named"] == r["truth"] and r["truth"] != "none" and not r["final_ratio"] <= 1.5:
            lines.append(f"  gap above 1.5 x noise: truth {r['truth']} {np.round(r['values'], 4).tolist()}: "
                         f"final {r['final_ratio']:.2f} x noise (after first step {r['ratio_after_first']:.2f}); "
                         f"{r['verdict'][:120]}")
    return "\n".join(lines)
