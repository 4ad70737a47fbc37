"""Hypothesis strategies over the plain-numpy samplers of :mod:`problems.generator`.

The sampler makes its random choices through a :class:`problems.generator.Draws`; here each
choice is a hypothesis strategy, so that the property tests' examples shrink, while
``evaluation/filter_audit.py`` draws the same kind of problem from a seeded numpy stream
(evaluation never imports tests).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import strategies as st

from problems.generator import property_problem

FINITE = dict(allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _option(o: Any) -> st.SearchStrategy:
    if o is None:
        return st.none()
    if isinstance(o, tuple):
        return st.floats(*o, **FINITE)
    return st.just(o)


class HypothesisDraws:
    """:class:`problems.generator.Draws` through hypothesis's ``draw``."""

    def __init__(self, draw):
        self._draw = draw

    def integer(self, lo: int, hi: int) -> int:
        return self._draw(st.integers(lo, hi))

    def boolean(self) -> bool:
        return self._draw(st.booleans())

    def uniform(self, lo: float, hi: float) -> float:
        return self._draw(st.floats(lo, hi, **FINITE))

    def uniforms(self, lo: float, hi: float, size: int) -> np.ndarray:
        return np.asarray(self._draw(st.lists(st.floats(lo, hi, **FINITE), min_size=size, max_size=size)))

    def one_of(self, *options: Any) -> Any:
        return self._draw(st.one_of(*(_option(o) for o in options)))


@st.composite
def problems(draw, max_points=60):
    """The property tests' problems (:func:`problems.generator.property_problem`)."""
    return property_problem(HypothesisDraws(draw), max_points)
