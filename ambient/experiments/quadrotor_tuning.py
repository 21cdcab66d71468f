"""Tuning the quadrotor's hover designs on random attitudes, judged on held-out ones.

[``quadrotor_tuning_study``][ambient.experiments.quadrotor_tuning_study] tunes the weights of
the ambient hover LQR ([``HoverLQRWeights``][ambient.quadrotor.HoverLQRWeights]; optionally
Lee's gains, [``LeeGains``][ambient.quadrotor.LeeGains]) with [``ambient.tune``][] on a few
uniform attitudes ([``sample_initial_states``][ambient.experiments.sample_initial_states]) over
a short horizon, with the LQR's own quadratic cost
([``QuadraticCost``][ambient.QuadraticCost] of
[``default_weights``][ambient.quadrotor.default_weights]) and ``failure_cost``, so a start that
the design cannot recover costs a penalty instead of making the mean ``nan``. Untuned and tuned
designs then fly from held-out attitudes (another seed) through
[``ambient.simulate_batch``][] with the Monte-Carlo's recovery rule (position, geodesic
attitude and rate all within ``THRESHOLD`` to the end; [``ambient.experiments``][] Monte-Carlo
module): the recovered fraction with its 95% Wilson interval and the median final position
error. Tuned and untuned designs fly from the same held-out states, so each tuned design is
compared with its untuned one pairwise ([``paired_comparison``][ambient.experiments.paired_comparison],
the Monte-Carlo's: McNemar's exact test on the states one recovers and the other does not, and
the paired difference of the recovered fractions with its interval).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._batch.report import binomial_interval
from .._batch.sweep import simulate_batch
from .._simulation.solvers import RK4
from .._tune.cost import MonteCarloCost, QuadraticCost
from .._tune.tune import tune
from .._validate import positive_int
from ..quadrotor._design import default_weights, hover_lqr
from ..quadrotor._lee import LeeController
from ..quadrotor._model import Quadrotor
from ..quadrotor._reference import hover_reference
from ..quadrotor._tuning import HoverLQRWeights, LeeGains
from .montecarlo import RECOVERED_ON, THRESHOLD, paired_comparison, sample_initial_states


@dataclasses.dataclass(frozen=True)
class TuningOutcome:
    """One controller on the held-out states: ``n``, ``recovered`` (fraction),
    ``recovered_ci`` (95% Wilson), ``median_final_err_x`` (m), ``statuses`` (counts) and
    ``recovered_each`` (per held-out state, in order, whether it recovered: bool, shape
    ``(n,)``)."""

    n: int
    recovered: float
    recovered_ci: tuple[float, float]
    median_final_err_x: float
    statuses: dict[str, int]
    recovered_each: np.ndarray


def tuned_against_untuned(held_out: dict[str, TuningOutcome]) -> dict[str, dict]:
    """Each tuned design (``"<name>_tuned"``) against its untuned one (``"<name>"``) on the
    same held-out states: ``"<name>_tuned"`` -> [``paired_comparison``][ambient.experiments.paired_comparison]
    with ``a`` the untuned and ``b`` the tuned design (``only_a``: recovered untuned only;
    ``difference``: tuned minus untuned)."""
    return {
        name: paired_comparison(held_out[name[: -len("_tuned")]].recovered_each, o.recovered_each)
        for name, o in held_out.items()
        if name.endswith("_tuned") and name[: -len("_tuned")] in held_out
    }


@dataclasses.dataclass(frozen=True)
class QuadrotorTuningStudy:
    """What [``quadrotor_tuning_study``][ambient.experiments.quadrotor_tuning_study] returns:
    ``held_out`` (controller name -> [``TuningOutcome``][ambient.experiments.TuningOutcome]:
    ``"lqr"``, ``"lqr_tuned"``, ``"lee"``, and ``"lee_tuned"`` when Lee was tuned),
    ``tuning`` (design -> its [``TuneResult``][ambient.TuneResult]), ``settings``, and
    ``paired`` (tuned design -> its paired comparison with the untuned one on the same held-out
    states, [``tuned_against_untuned``][ambient.experiments.tuned_against_untuned])."""

    held_out: dict[str, TuningOutcome]
    tuning: dict
    settings: dict
    paired: dict[str, dict]

    def summary(self) -> str:
        """A plain-text table: one line per controller."""
        lines = []
        for name, o in self.held_out.items():
            lo, hi = o.recovered_ci
            lines.append(
                f"{name:10s} recovered {o.recovered:.3f} [{lo:.3f}, {hi:.3f}] of {o.n}, "
                f"median final |e_x| {o.median_final_err_x:.3g} m"
            )
        for name, d in self.paired.items():
            lo, hi = d["difference_ci"]
            lines.append(
                f"{name:10s} against untuned, same states: recovered untuned only {d['only_a']}, "
                f"tuned only {d['only_b']}, McNemar p = {d['p_value']:.2g}, difference "
                f"{d['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}]"
            )
        for name, r in self.tuning.items():
            lines.append(
                f"{name:10s} training cost {r.initial_loss:.4g} -> {r.best_loss:.4g} "
                f"(step {r.best_step}), failures {r.failures[0]} -> {r.failures[r.best_step]}"
            )
        return "\n".join(lines)


def quadrotor_tuning_study(
    *,
    n_train: int = 8,
    n_test: int = 200,
    train_seed: int = 1,
    test_seed: int = 2,
    train_t1: float = 2.0,
    train_dt: float = 0.005,
    steps: int = 30,
    learning_rate: float = 0.03,
    failure_cost: float = 1e5,
    test_t1: float = 10.0,
    test_dt: float = 0.005,
    tune_lee: bool = False,
) -> QuadrotorTuningStudy:
    """Tune on ``n_train`` uniform attitudes (seed ``train_seed``) over ``[0, train_t1]`` (RK4
    at ``train_dt``, Adam for ``steps`` at ``learning_rate``, ``failure_cost`` per failed
    start), then evaluate untuned and tuned designs on ``n_test`` held-out attitudes (seed
    ``test_seed``) over ``[0, test_t1]`` (RK4 at ``test_dt``, saved every 0.01 s). ``tune_lee``
    also tunes Lee's gains (its reverse mode compiles for minutes).

    **Returns:** a [``QuadrotorTuningStudy``][ambient.experiments.QuadrotorTuningStudy].
    """
    n_train, n_test = positive_int("n_train", n_train), positive_int("n_test", n_test)
    quad = Quadrotor()
    lqr, _ = hover_lqr(quad)
    lee = LeeController(hover_reference(quad), quad)
    train = sample_initial_states(train_seed, n_train)
    cost = MonteCarloCost(
        train, np.linspace(0.0, train_t1, int(round(train_t1 / 0.02)) + 1), dt=train_dt,
        running_cost=QuadraticCost(*default_weights(quad)), failure_cost=failure_cost,
    )  # fmt: skip
    tuning = {"lqr": tune(HoverLQRWeights(quad), quad, lqr, cost, steps=steps,
                          learning_rate=learning_rate)}  # fmt: skip
    controllers = {"lqr": lqr, "lqr_tuned": tuning["lqr"].controller, "lee": lee}
    if tune_lee:
        tuning["lee"] = tune(LeeGains(), quad, lee, cost, steps=steps, learning_rate=learning_rate)
        controllers["lee_tuned"] = tuning["lee"].controller

    test = sample_initial_states(test_seed, n_test)
    ts = np.linspace(0.0, test_t1, int(round(test_t1 / 0.01)) + 1)
    held_out = {}
    for name, ctrl in controllers.items():
        res = simulate_batch(quad, ctrl, test, ts, solver=RK4(), dt=test_dt, threshold=THRESHOLD,
                             converge_on=list(RECOVERED_ON), chunk_size=n_test)  # fmt: skip
        k = int(np.sum(res.converged))
        names, counts = np.unique(np.asarray(res.status), return_counts=True)
        held_out[name] = TuningOutcome(
            n=n_test,
            recovered=k / n_test,
            recovered_ci=binomial_interval(k, n_test),
            median_final_err_x=float(np.nanmedian(np.asarray(res.final_metrics["err_x"]))),
            statuses=dict(zip(names.tolist(), counts.tolist(), strict=True)),
            recovered_each=np.asarray(res.converged, dtype=bool),
        )
    settings = {
        "n_train": n_train, "n_test": n_test, "train_seed": train_seed, "test_seed": test_seed,
        "train_t1": train_t1, "train_dt": train_dt, "steps": steps,
        "learning_rate": learning_rate, "failure_cost": failure_cost, "test_t1": test_t1,
        "test_dt": test_dt, "threshold": THRESHOLD, "recovered_on": list(RECOVERED_ON),
    }  # fmt: skip
    return QuadrotorTuningStudy(held_out, tuning, settings, tuned_against_untuned(held_out))
