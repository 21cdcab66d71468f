"""The scripts in examples/ run and do what their docstrings say."""

import pathlib
import runpy

import numpy as np

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def test_rigid_body_lqr_example_stabilizes_from_170_degrees(capsys):
    ns = runpy.run_path(str(EXAMPLES / "rigid_body_lqr.py"), run_name="__main__")
    out = capsys.readouterr().out
    angle = np.rad2deg(ns["angle"])
    assert abs(angle[0] - 170.0) < 1e-6
    assert angle[-1] < 0.1
    assert ns["traj"].metrics["drift"].max() < 1e-6
    # k_e = 0 leaves the six normal modes uncontrollable at 0, and the script shows the error.
    assert "k_e = 0:" in out and "k_e > 0" in out
