"""The ``ahrs`` filters from large initial errors: the columns of the estimation tutorial's
large-error table, on the same seeds as the JAX estimators (``split(PRNGKey(2), n)``).

    python benchmarks/bench_ahrs_large_errors.py [--n 1000] [--workers 2] [--out FILE]
        [--only 90_noise haar_clean ...]

Each cell is ``n`` runs of 100 s, one ``ahrs`` filter at a time in ``workers`` processes;
about 7 min (Mahony) and 14 min (EKF) a column at ``n = 1000`` on two workers. The output
file is rewritten after every cell and cells already in it are skipped, so an interrupted
run resumes where it stopped.
"""

import argparse
import functools
import json
import os
import time

from ambient.experiments import estimation as E

COLUMNS = {E.large_error_label(a, z): (a, z) for z in (False, True) for a in E.LARGE_ERRORS}
FILTERS = ("ahrs_mahony", "ahrs_ekf")


def cell(which: str, angle, noise: bool, n: int, workers: int) -> dict:
    make = functools.partial(E.large_error_scenario, angle_deg=angle, noise=noise, duration=100.0)
    t = time.time()
    r = E.ahrs_runs(which, make, n, seed=2, workers=workers)
    return {"n": n, "seed": 2, **E.convergence(r), "seconds": time.time() - t}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--workers", type=int, default=os.cpu_count())
    p.add_argument("--out", default="benchmarks/results/estimation_ahrs_large_n1000.json")
    p.add_argument("--only", nargs="*", choices=sorted(COLUMNS), default=None)
    a = p.parse_args()
    res = {}
    if os.path.exists(a.out):
        with open(a.out) as f:
            res = json.load(f)
    for label in a.only or COLUMNS:
        angle, noise = COLUMNS[label]
        for which in FILTERS:
            if label in res.get(which, {}):
                continue
            res.setdefault(which, {})[label] = cell(which, angle, noise, a.n, a.workers)
            print(which, label, res[which][label], flush=True)
            with open(a.out, "w") as f:
                json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
