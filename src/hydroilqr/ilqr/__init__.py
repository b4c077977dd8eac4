"""The solver: options, backward pass with box QP, line search, stop rule, iLQR, the portfolio
of configurations and the diagnosis of a solve stuck before contact."""
