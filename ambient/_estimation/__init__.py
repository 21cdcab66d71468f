"""Estimation on the ambient embedding, generic over the contract: the sensor model, the ambient
observer and EKFs (attitude, navigation), the baselines (a multiplicative EKF and Mahony's
filter), the one scan of a run and the output-feedback loops. The scenarios the filters are
measured on are experiments (``ambient/experiments/attitude_scenarios.py``)."""
