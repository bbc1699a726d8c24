"""The station's progress line (gcs.report.console.progress_line): the format the terminal
shows, and the integration tests scrape (`phase 1/`)."""

from __future__ import annotations

import numpy as np

from gcs.guidance import GuidanceParams
from gcs.mission import LinkingController
from gcs.report.console import progress_line


def test_the_progress_line() -> None:
    ctrl = LinkingController(list(range(1, 21)), GuidanceParams())
    pos = np.array([[10.0 * k, 0.0] for k in range(20)])
    out = ctrl.tick(12.34, pos)
    line = progress_line(12.34, ctrl.plan, out.sample, connected=19, lost=1, not_offboard=2)
    assert line.startswith("[   12.3 s] phase 1/5 | pair distances (m): ")
    assert line.endswith(" ... | 19 connected, 1 lost, 2 not in offboard")
    assert line.count(",") == 7 + 2  # 8 distances shown, then the counts
    assert progress_line(3.0, ctrl.plan, None, connected=20, lost=0, not_offboard=0) == (
        "[    3.0 s] phase 1/5 | 20 connected, 0 lost")
