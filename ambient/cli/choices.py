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
