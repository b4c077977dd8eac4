"""The bottom layer, numpy only: errors and input checks, the state manifold, solve results."""
