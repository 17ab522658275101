"""Scalar functions for the laws a spec writes itself (e.g. a machine's motion x(t) in memory
and time): trigonometry and the components of vectors."""
from __future__ import annotations

import math

import numpy as np


def cos(x: float) -> float:
    return math.cos(float(x))


def sin(x: float) -> float:
    return math.sin(float(x))


def component(v: np.ndarray, k: int) -> float:
    """The k-th component (from 0) of a vector."""
    return float(np.asarray(v, dtype=np.float64).reshape(-1)[int(k)])
