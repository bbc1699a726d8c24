"""World._check_collisions against a plain all-pairs reference check: the same collisions,
in the same order, with the same distances, and the same contacts kept, over random crowded
worlds with latched groups, armed and approaching latches and lingering contacts."""

from __future__ import annotations

import random

import numpy as np

from vehicle_sim.world import CONTACT_RELEASE_FACTOR, World, WorldConfig


def reference_check(world: World) -> None:
    """The reference collision check: all pairs, every tick."""
    r = world.cfg.collision_radius_m
    if r <= 0:
        return
    pos = world.fleet.pos_ned_m
    release = r * CONTACT_RELEASE_FACTOR
    north = pos[:, 0]
    order = np.argsort(north)
    gaps = np.diff(north[order])
    if not world._contacts and (gaps.size == 0 or float(gaps.min()) > release):
        return
    diff = pos[:, None, :] - pos[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    near = np.argwhere(np.triu(dist < release, k=1))
    group = world.fleet.group
    exempt = (world._exempt_groups() if world.latch_armed or world.latch_approach else set())
    still: set[tuple[int, int]] = set()
    for i, j in near.tolist():
        if group[i] == group[j]:
            continue
        d = float(dist[i, j])
        pair = (i, j)
        if pair in world._contacts:
            still.add(pair)
            continue
        if d < r and (int(group[i]), int(group[j])) not in exempt:
            still.add(pair)
            world._collide(i, j, d)
    world._contacts = still


def _world(n: int) -> World:
    start = np.zeros((n, 2))
    return World(start, WorldConfig(), log=lambda _text: None)


def test_the_collision_check_matches_the_all_pairs_check() -> None:
    rng = random.Random(3)
    collisions = 0
    for trial in range(60):
        n = rng.randint(2, 12)
        ours, ref = _world(n), _world(n)
        for _ in range(rng.randint(0, 3)):  # some latched groups
            a, b = rng.sample(range(n), 2)
            for w in (ours, ref):
                w.fleet.latch(a, b)
        for _ in range(rng.randint(0, 3)):  # armed and approaching latches
            a, b = rng.sample(range(n), 2)
            table = "latch_armed" if rng.random() < 0.5 else "latch_approach"
            for w in (ours, ref):
                getattr(w, table)[a] = b
        spread_m = rng.choice([0.3, 0.6, 1.5, 10.0])
        for _step in range(25):
            pos = np.array([[rng.uniform(0, spread_m), rng.uniform(0, spread_m),
                             rng.uniform(-spread_m, 0)] for _ in range(n)])
            if rng.random() < 0.1:
                pos[rng.randrange(n)] = np.nan
            if rng.random() < 0.2:  # a release or a new latch between checks
                a, b = rng.sample(range(n), 2)
                latch = rng.random() < 0.5
                for w in (ours, ref):
                    if latch:
                        w.fleet.latch(a, b)
                    else:
                        w.fleet.release(a)
            for w in (ours, ref):
                w.fleet.pos_ned_m[:] = pos
            ours._check_collisions()
            reference_check(ref)
            assert ours._contacts == ref._contacts, trial
            assert ours.collisions == ref.collisions
            assert [(e.kind, e.sysids, e.distance_m, e.text) for e in ours.events] == [
                (e.kind, e.sysids, e.distance_m, e.text) for e in ref.events]
        collisions += ref.collisions
    assert collisions > 100
