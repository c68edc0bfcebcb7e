"""The fruit order that minimises a cost of the moves between fruits.

``cost_order(first, step, last)``: ``first[i]`` is the cost of going from the start to fruit
i, ``step[i, j]`` from fruit i to fruit j (over the box, in the direct cycle), ``last[i]``
from fruit i to the end. Exact (Held-Karp dynamic programming over subsets) up to
``EXACT_UP_TO`` fruits; beyond, nearest neighbour then 2-opt, which is not always exact.
Ties go to the earlier fruit of the call.
"""

from __future__ import annotations

import numpy as np

EXACT_UP_TO = 10


def order_cost(order, first, step, last) -> float:
    order = list(order)
    if not order:
        return 0.0
    total = float(first[order[0]]) + float(last[order[-1]])
    return total + float(sum(step[a, b] for a, b in zip(order[:-1], order[1:])))


def cost_order(first, step, last) -> tuple[int, ...]:
    """The order of ``range(len(first))`` minimising ``order_cost`` (module docstring)."""
    first, step, last = np.asarray(first, float), np.asarray(step, float), np.asarray(last, float)
    n = len(first)
    if n <= 1:
        return tuple(range(n))
    if n <= EXACT_UP_TO:
        return _held_karp(first, step, last)
    return _two_opt(_nearest(first, step), first, step, last)


def _held_karp(first, step, last) -> tuple[int, ...]:
    n = len(first)
    full = 1 << n
    best = np.full((full, n), np.inf)
    back = np.full((full, n), -1, dtype=np.int64)
    for i in range(n):
        best[1 << i, i] = first[i]
    for mask in range(1, full):
        row = best[mask]
        for j in range(n):
            if not mask & (1 << j) or not np.isfinite(row[j]):
                continue
            for k in range(n):
                if mask & (1 << k):
                    continue
                m2 = mask | (1 << k)
                c = row[j] + step[j, k]
                if c < best[m2, k] - 1e-12:
                    best[m2, k] = c
                    back[m2, k] = j
    totals = best[full - 1] + last
    j = int(np.argmin(totals))
    order, mask = [], full - 1
    while j >= 0:
        order.append(j)
        j, mask = int(back[mask, j]), mask & ~(1 << j)
    return tuple(reversed(order))


def _nearest(first, step) -> list[int]:
    n = len(first)
    left = set(range(n))
    cur = int(np.argmin(first))
    order = [cur]
    left.remove(cur)
    while left:
        cur = min(left, key=lambda k: (step[cur, k], k))
        order.append(cur)
        left.remove(cur)
    return order


def _two_opt(order, first, step, last) -> tuple[int, ...]:
    best = order_cost(order, first, step, last)
    improved = True
    while improved:
        improved = False
        for a in range(len(order) - 1):
            for b in range(a + 1, len(order)):
                cand = order[:a] + order[a:b + 1][::-1] + order[b + 1:]
                c = order_cost(cand, first, step, last)
                if c < best - 1e-12:
                    order, best, improved = cand, c, True
    return tuple(order)


__all__ = ["EXACT_UP_TO", "cost_order", "order_cost"]
