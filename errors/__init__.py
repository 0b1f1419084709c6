"""Error model of the micro-CMM (paper §5.1): parameters, Jacobian, covariance, Monte Carlo."""
