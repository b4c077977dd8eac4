"""Jacobians of the discrete dynamics by a pluggable method: autodiff, finite differences, the
``auto`` rule, keypoint interpolation, the same on a worker pool, and reuse of exact Jacobians
at knots seen before (receding horizon)."""

from hydroilqr.derivatives.keypoints import KeypointDifferentiator
from hydroilqr.derivatives.methods import (
    AUTODIFF_FROM_PARTIALS,
    DERIVATIVE_METHODS,
    AutodiffJacobian,
    AutoSelect,
    CentralDifference,
    DerivativeMethod,
    Differentiator,
    ForwardDifference,
    innermost,
    make_differentiator,
    method_name,
)
from hydroilqr.derivatives.parallel import ParallelDifferentiator, parallelize
from hydroilqr.derivatives.reuse import ReuseJacobians, with_reuse

__all__ = [
    "AUTODIFF_FROM_PARTIALS",
    "DERIVATIVE_METHODS",
    "AutoSelect",
    "AutodiffJacobian",
    "CentralDifference",
    "DerivativeMethod",
    "Differentiator",
    "ForwardDifference",
    "KeypointDifferentiator",
    "ParallelDifferentiator",
    "ReuseJacobians",
    "innermost",
    "make_differentiator",
    "method_name",
    "parallelize",
    "with_reuse",
]
