"""Jacobians of the discrete dynamics by a pluggable method: autodiff, finite differences, the
``auto`` rule, keypoint interpolation, and the same on a worker pool."""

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
    "innermost",
    "make_differentiator",
    "method_name",
    "parallelize",
]
