"""Dijkstra's shortest paths from one node, shared by the exact planners (rectangles: :mod:`visgraph`; polygon
fields: :mod:`polygon_planner`), which differ only in how a node's out-edges are listed."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterable

__all__ = ["dijkstra"]


def dijkstra(
    size: int, start: int, goal: int, out_edges: Callable[[int], Iterable[tuple[float, int]]]
) -> tuple[list[float], list[int]]:
    """Shortest distances from ``start`` over nodes ``0..size-1``, stopping once ``goal`` is settled.

    Args:
        size: the number of nodes.
        start, goal: node indices.
        out_edges: ``u -> [(length, v), ...]``, the edges leaving ``u`` in the order they are relaxed (``inf``:
            no edge); a node is pushed again only on a strictly shorter distance, so ties keep the first.

    Returns:
        ``dist`` ``[size]`` (``inf``: not reached) and ``prev`` ``[size]`` (predecessor on the path, -1: none).
    """
    dist = [math.inf] * size
    prev = [-1] * size
    done = [False] * size
    dist[start] = 0.0
    heap: list[tuple[float, int]] = [(0.0, start)]
    while heap:
        du, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == goal:
            break
        for w, v in out_edges(u):
            if w < math.inf and not done[v] and du + w < dist[v]:
                dist[v] = du + w
                prev[v] = u
                heapq.heappush(heap, (dist[v], v))
    return dist, prev
