"""Controller design on linear(ized) systems: LQR, pole placement, time-varying LQR, gain
scheduling, and the state-feedback controllers they produce."""
