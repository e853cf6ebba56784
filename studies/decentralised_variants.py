"""The decentralised estimators beside the centralised ones, on one scenario: one table.

Runs (or resumes) the same Monte Carlo case for each estimator variant, each into its own
folder ``OUT/<variant>`` (exactly ``dyncrb montecarlo --estimator ... --trials N --q Q
--scenario S --out OUT/<variant>``, so the CLI resumes them too), and prints the table of
issue 12 from their ``summary.json``: RMSE / matching bound over the window (the quadratic
means of the harness), ANEES and position ANEES, the largest per-satellite position NEES
against chi-square(3) at 1e-3 for all trials' satellite-epochs, the messages and bytes per
link and epoch (``estimator_costs``) and the seconds per trial (mean of the trials' wall
times, which depend on the machine's load: say so with the numbers).

    python studies/decentralised_variants.py --out results/mc/variants [--trials 20]
        [--q 0] [--scenario walker_12x10] [--table-only] [--variants naive reff ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from _provenance import commit

# name -> (estimator, options); the order of the table
VARIANTS: dict[str, tuple[str, dict]] = {
    "naive": ("ekf-local", {"neighbours": "naive"}),
    "reff": ("ekf-local", {"neighbours": "reff"}),
    "consistent": ("ekf-local", {"neighbours": "consistent"}),
    "distributed": ("distributed", {}),
    "distributed_loss0.1": ("distributed", {"message_loss": 0.1}),
    "truth": ("ekf-local", {"neighbours": "truth"}),
    "ekf-joint": ("ekf-joint", {}),
    "fg-batch": ("fg-batch", {}),
}
WHAT = {
    "naive": "decentralised: neighbours' estimates taken as exact",
    "reff": "decentralised: neighbours' variance added to the range noise",
    "consistent": "decentralised: neighbourhood EKFs, covariance intersection every 10 epochs",
    "distributed": "decentralised: distributed information filter (docs/distributed.md)",
    "distributed_loss0.1": "the same, 10 % of the solver messages lost",
    "truth": "oracle: neighbours' true positions (per-satellite bound)",
    "ekf-joint": "centralised EKF",
    "fg-batch": "centralised gtsam batch smoother",
}


def run_variant(name: str, out: Path, scenario: str, trials: int, q: float) -> dict:
    """Run or resume one variant (the CLI's configuration) and return its summary."""
    from dyncrb.montecarlo import MonteCarloConfig, run_montecarlo
    from dyncrb.scenario import load_scenario

    est, opts = VARIANTS[name]
    sc = load_scenario(scenario)
    cfg = MonteCarloConfig(scenario=sc, estimator=est, trials=trials, q_m2_s3=q,
                           t_converged_s=min(1000.0, 0.5 * float(sc.t_s[-1])), **opts)
    return run_montecarlo(cfg, out / name, workers=1, progress=True)


def row(name: str, s: dict, folder: Path) -> dict:
    """The table's numbers of one variant from its ``summary.json`` and trial files."""
    m = s["matching_bound"]
    eff = s["efficiency"][m]
    c = s.get("estimator_costs") or {}
    b = c.get("bytes_per_link_epoch")
    msgs = c.get("steps_per_epoch", c.get("messages_per_link_epoch"))
    if "rounds_per_epoch" in c:  # distributed: rounds + the range exchange
        msgs = c["rounds_per_epoch"] + 1
    walls = [float(np.load(f)["wall_s"]) for f in sorted((folder / "trials").glob("*.npz"))]
    nm = s["nees_pos_sat_max"]
    return {"variant": name, "what": WHAT[name], "bound": m, "trials": s["n_trials"],
            "ratio": eff["window_ratio"], "ratio_se": eff["window_ratio_se"],
            "anees": s["anees"]["window_mean"], "anees_pos": s["anees_pos"]["window_mean"],
            "nees_pos_sat_max": nm["window_max"],
            "nees_threshold": nm["chi2_3_threshold_1e-3_all_trials"],
            "messages_per_link_epoch": msgs,
            "bytes_per_link_epoch": None if b is None else b["total"],
            "s_per_trial": float(np.mean(walls)) if walls else None}


def _g(x: float | None, fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def markdown(rows: list[dict]) -> str:
    """The rows as a markdown table."""
    lines = [("| variant | RMSE / bound, window (bound) | ANEES (position) | largest "
             "per-satellite position NEES (threshold) | messages per link and epoch | bytes "
             "per link and epoch | s per trial |"), "|---|---|---|---|---|---|---|"]
    for r in rows:
        big = r["ratio"] >= 100
        ratio = (f"{r['ratio']:.4g} +- {r['ratio_se']:.2g}" if big
                 else f"{r['ratio']:.3f} +- {r['ratio_se']:.3f}")
        an = (f"{r['anees']:.3g} ({r['anees_pos']:.3g})" if r["anees"] > 100
              else f"{r['anees']:.3f} ({r['anees_pos']:.3f})")
        msgs = r["messages_per_link_epoch"]
        lines.append(
            f"| `{r['variant']}`: {r['what']} | {ratio} ({r['bound']}) | {an} | "
            f"{r['nees_pos_sat_max']:.3g} ({r['nees_threshold']:.3g}) | "
            f"{'central' if msgs is None else format(msgs, 'g')} | "
            f"{'central' if r['bytes_per_link_epoch'] is None else format(r['bytes_per_link_epoch'], ',.0f')} | "
            f"{_g(r['s_per_trial'], '.1f')} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("results/mc/variants"))
    p.add_argument("--scenario", default="walker_12x10")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--q", type=float, default=0.0)
    p.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    p.add_argument("--table-only", action="store_true",
                   help="read the finished summaries, run nothing")
    a = p.parse_args(argv)
    rows = []
    for name in a.variants:
        f = a.out / name / "summary.json"
        if not a.table_only:
            run_variant(name, a.out, a.scenario, a.trials, a.q)
        if not f.exists():
            print(f"{name}: no {f} yet", file=sys.stderr)
            continue
        rows.append(row(name, json.loads(f.read_text()), a.out / name))
    print(markdown(rows))
    (a.out / "variants.json").write_text(json.dumps({"rows": rows, "commit": commit(),
                                                        "trials": a.trials, "q_m2_s3": a.q,
                                                        "scenario": a.scenario}, indent=1))
    print(f"wrote {a.out / 'variants.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
