"""The order of the picks in a crowded truss: a ripe fruit in another's way goes first.

A fruit is *crowded* when no reachable approach of it keeps ``comfort_m`` (1 cm, the planner's
comfortable clearance, :meth:`~p2ag.decision.grasp.GraspPlanner.ranked`) between the gripper's
swept volume and every other fruit of the map; it is *blocked* when the best one's clearance is
below zero. Its *blockers* are the map fruit within ``comfort_m`` of the corridor of its most
promising reachable approach: the one whose blockers may all be picked now, then the one with the
fewest blockers, then the most clearance.

Among the fruit that may be picked now (pick probability at least the threshold), one that stands
in the way of a crowded fruit labelled ripe goes first; among those, the most probable. The harvest
loop then looks again (four fresh views, a new map: :class:`~p2ag.harvest.loop.HarvestLoop`), so
the freed fruit's corridor is checked against what is really left on the plant.

A blocker is never picked *because* it blocks: it passes the pick gate and the pick model like any
other fruit, so the order changes which safe pick comes first, never whether a pick is safe. A
fruit whose blockers may not be picked (not ripe, stopped by the gate, below the threshold) is not
freed; when its best corridor is blocked it waits, and a harvest that ends with it still waiting
loses it as ``no_clear_approach``: the arm never pushes through a fruit. Clearance is checked
against the map's fruit only, never the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from p2ag.decision.grasp import GraspCandidate, GraspPlanner
from p2ag.jsontypes import JsonObject
from p2ag.types import Fruit

COMFORT_M = 0.01


@dataclass(frozen=True)
class Crowding:
    """A crowded fruit: the clearance of its best reachable approach, and what is in the way."""

    fruit_id: int
    clearance_m: float
    blockers: tuple[int, ...]  # map fruit within ``comfort_m`` of its most promising approach's corridor
    freeable: bool  # every blocker may be picked now

    def to_json(self) -> JsonObject:
        return {"fruit_id": self.fruit_id, "clearance_m": round(self.clearance_m, 4),
                "blockers": [int(b) for b in self.blockers], "freeable": self.freeable}


def crowding(fruit: Fruit, fruits: Sequence[Fruit], candidates: Sequence[GraspCandidate], planner: GraspPlanner,
             pickable: set[int], comfort_m: float = COMFORT_M) -> Crowding | None:
    """How ``fruit`` is crowded among ``fruits`` (None when one of its reachable ``candidates``
    keeps ``comfort_m`` of clearance, or none is reachable); ``pickable``: the ids that may be picked now."""
    reach = [g for g in candidates if g.reachable]
    if not reach:
        return None
    clearance = max(float(g.clearance_m) for g in reach)
    if clearance >= comfort_m:
        return None
    others = [o for o in fruits if o.id != fruit.id]
    obstacles = [(o.center_base_m, o.radius_m) for o in others]
    best: tuple[tuple[bool, int, float], tuple[int, ...]] | None = None
    for g in reach:
        gaps = g.gaps if g.gaps is not None else \
            {int(o.id): float(x) for o, x in zip(others, planner.gaps(g.center, g.approach, fruit.radius_m, obstacles))}
        ids = tuple(sorted(k for k, gap in gaps.items() if gap < comfort_m))
        key = (not set(ids) <= pickable, len(ids), -float(g.clearance_m))
        if best is None or key < best[0]:
            best = (key, ids)
    assert best is not None
    blockers = best[1]
    return Crowding(int(fruit.id), clearance, blockers, set(blockers) <= pickable)


def crowded_fruit(fruits: Sequence[Fruit], candidates: Mapping[int, Sequence[GraspCandidate]], planner: GraspPlanner,
                  pickable: set[int], comfort_m: float = COMFORT_M) -> dict[int, Crowding]:
    """Every crowded fruit among those with ``candidates`` (the fruit still to be picked)."""
    out: dict[int, Crowding] = {}
    for f in fruits:
        cands = candidates.get(f.id)
        if not cands:
            continue
        c = crowding(f, fruits, cands, planner, pickable, comfort_m)
        if c is not None:
            out[int(f.id)] = c
    return out


def frees(fruit_id: int, crowded: Mapping[int, Crowding]) -> list[int]:
    """The crowded fruit that picking ``fruit_id`` helps free (it is one of their blockers, and
    all their blockers may be picked)."""
    return sorted(k for k, c in crowded.items() if c.freeable and fruit_id in c.blockers and k != fruit_id)


def first_pick(fruits: Sequence[Fruit], probabilities: Mapping[int, float], threshold: float,
               crowded: Mapping[int, Crowding]) -> Fruit | None:
    """The fruit to pick first: among those at or over ``threshold``, one in a crowded fruit's way
    first, then the most probable; None when none is over it."""
    ready = [f for f in fruits if probabilities.get(f.id, 0.0) >= threshold and probabilities.get(f.id, 0.0) > 0.0]
    if not ready:
        return None
    return max(ready, key=lambda f: (bool(frees(f.id, crowded)), probabilities[f.id]))
