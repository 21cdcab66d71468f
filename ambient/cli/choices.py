"""The experiments ``ambient reproduce`` runs, by name: one list for the parser and the runner
(kept apart from ``reproduce.py`` so that building the parser imports no experiment)."""

EXPERIMENTS = (
    "stabilization",
    "tracking",
    "drift",
    "quadrotor",
    "quadrotor-montecarlo",
    "estimation",
    "output-feedback",
    "rotorpy",
)

#: The options of ``ambient reproduce`` that each experiment takes; the others are refused
#: for it (an experiment that ignored ``--n`` would run at its own size unseen).
OPTIONS = {
    "quadrotor-montecarlo": ("n", "seed"),
    "estimation": ("n", "seed"),
    "output-feedback": ("n", "seed"),
}
