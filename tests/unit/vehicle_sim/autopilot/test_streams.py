"""ChannelStreams.due against a plain reference schedule (due ids, next due times and
the earliest due time recomputed from scratch each call), over a long random run with
interval changes and jumps in time."""

from __future__ import annotations

import math
import random

from vehicle_sim.autopilot.streams import STREAMABLE, ChannelStreams


def reference_due(s: ChannelStreams, t_s: float) -> list[int]:
    if t_s + 1e-9 < s.earliest_s:
        return []
    out: list[int] = []
    for msg_id, due in s.next_due_s.items():
        if t_s + 1e-9 >= due:
            out.append(msg_id)
            iv = s.interval_s[msg_id]
            next_due = due + iv
            if next_due <= t_s + 1e-9:
                next_due = (math.floor(t_s / iv + 1e-9) + 1) * iv
            s.next_due_s[msg_id] = next_due
    s.earliest_s = min(s.next_due_s.values(), default=math.inf)
    return out


def test_due_matches_the_plain_schedule() -> None:
    rng = random.Random(1)
    ours, ref = ChannelStreams(0.02), ChannelStreams(0.02)
    t = 0.0
    for _ in range(100_000):
        t += 0.02 if rng.random() < 0.99 else rng.uniform(0.0, 5.0)
        if rng.random() < 0.01:
            mid = rng.choice(sorted(STREAMABLE))
            iv = rng.choice([None, 0.0, 0.05, 0.1, 1 / 3, 1.0, 2.5, math.inf])
            ours.set_interval(mid, iv, t)
            ref.set_interval(mid, iv, t)
        assert ours.due(t) == reference_due(ref, t)
        assert ours.next_due_s == ref.next_due_s
        assert ours.earliest_s == ref.earliest_s
