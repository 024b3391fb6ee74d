"""Formulations shared by the MPC instances of one process.

The evaluation runner builds one agent per episode; building a CVXPY problem and extracting
its parameter map (:class:`agents.qp.data.AffineQPData`) costs 1-3.5 s CPU, a large part of an
episode. The problem, its Parameters and Variables are immutable structure on the fast path,
so instances of one formulation key share them and the extracted map; each instance builds
its own backends (persistent solvers, warm starts) and keeps its own parameter values.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

from agents.qp.data import AffineQPData

#: (the instance attributes that make up the CVXPY problem, its extracted QP map or None)
Formulation = tuple[dict[str, Any], AffineQPData | None]


class FormulationCache:
    """At most ``cap`` formulations by key, the oldest dropped beyond it."""

    def __init__(self, cap: int) -> None:
        self.cap = cap
        self._entries: dict[Hashable, Formulation] = {}

    def get(self, key: Hashable) -> Formulation | None:
        return self._entries.get(key)

    def put(self, key: Hashable, attributes: dict[str, Any], data: AffineQPData | None) -> None:
        if key not in self._entries and len(self._entries) >= self.cap:
            del self._entries[next(iter(self._entries))]
        self._entries[key] = (attributes, data)
