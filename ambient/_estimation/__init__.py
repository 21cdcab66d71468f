"""Attitude estimation on the ambient embedding: sensors, scenarios, the ambient observer and
EKF, and the baselines (a multiplicative EKF and Mahony's filter)."""
