"""How well r predicts the physics verification (issue 9 part 4), first version.

Run: ``python bench/bench_fidelity.py [--examples key wrench] [--grasps 10] [--random 10]
[--trials 10]``. For every example, with its suggested task and with no task, plans (default
sampling and robustness), then simulates the top ``--grasps`` grasps by r plus ``--random`` others
drawn from the rest (seeded), ``--trials`` trials each (`core.verify`), and prints per task:
Spearman ρ between r and simulated success over those grasps, mean |r − sim|, top-5 simulated
success, and the share of grasps with r ≥ 0.8 that fail in simulation (success < 0.5). Writes
bench/results/fidelity.json. Objects outside the examples (issue 9 asks for five) are not here yet.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

from core import plan  # noqa: E402
from core.examples import EXAMPLES, example_task, load_example  # noqa: E402
from core.planner import build_context  # noqa: E402
from core.schemas import TaskSpec  # noqa: E402
from core.verify import verify  # noqa: E402

log = logging.getLogger("bench_fidelity")
RESULTS = Path(__file__).resolve().parent / "results" / "fidelity.json"
#: A grasp "fails in simulation" below this success rate.
FAIL_BELOW = 0.5


def fidelity(name: str, task: dict, label: str, args: argparse.Namespace, cache: Path) -> dict:
    """Plan one example task, verify the chosen grasps, and return the agreement figures."""
    mesh = load_example(name)
    grasps, extra = args.grasps, args.random
    spec = TaskSpec.model_validate({**task, "sampling": {"num_grasps": args.num_grasps},
                                    "robustness": {"num_perturbations": args.perturbations},
                                    "verify": {"top_k": grasps + extra, "trials": args.trials}})
    result = plan(mesh, spec.model_copy(update={"verify": None}), workers=1)
    ranked = result.grasps
    rng = np.random.default_rng(0)
    rest = rng.permutation(np.arange(grasps, len(ranked)))[:extra] if len(ranked) > grasps else []
    chosen = ranked[:grasps] + [ranked[i] for i in sorted(rest)]
    ctx = build_context(mesh, spec)
    simulated, timing = verify(ctx, chosen, cache)
    r = np.array([g.quality for g in simulated])
    sim = np.array([g.sim.success_rate for g in simulated])
    rho = float(spearmanr(r, sim).statistic) if len(r) > 1 and r.std() > 0 and sim.std() > 0 else float("nan")
    high = r >= 0.8
    return {"object": name, "task": label, "grasps": len(simulated), "spearman_rho": rho,
            "mean_abs_r_minus_sim": float(np.abs(r - sim).mean()),
            "top5_sim_success": float(sim[:5].mean()),
            "share_r08_failing": float((sim[high] < FAIL_BELOW).mean()) if high.any() else float("nan"),
            "ms_per_trial": 1e3 * timing["per_trial"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", nargs="*", default=sorted(EXAMPLES))
    parser.add_argument("--grasps", type=int, default=10)
    parser.add_argument("--random", type=int, default=10)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--num-grasps", type=int, default=100, help="sampling.num_grasps")
    parser.add_argument("--perturbations", type=int, default=50, help="robustness.num_perturbations")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        for name in args.examples:
            for label, task in (("example", example_task(name)), ("none", {})):
                rows.append(fidelity(name, task, label, args, Path(cache)))
                row = rows[-1]
                log.info("%-13s %-7s rho %5.2f  mean|r-sim| %4.2f  top-5 sim %4.2f  r>=0.8 failing %4.2f  "
                         "%5.1f ms/trial", row["object"], row["task"], row["spearman_rho"],
                         row["mean_abs_r_minus_sim"], row["top5_sim_success"], row["share_r08_failing"],
                         row["ms_per_trial"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
