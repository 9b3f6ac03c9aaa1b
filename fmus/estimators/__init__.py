"""Estimators: the two-stage AR albedo estimator (paper Eq. 28-39), model-driven albedo filtering,
and the attitude filters (EKF with MRPs, SVD, SVD-aided EKF; paper Sec. III)."""
