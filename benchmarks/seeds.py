"""Plant seeds the benchmarks keep apart (docs/RESULTS.md says which set served for what).

Held-out plants are for a final measurement only: diagnosis and tuning scripts refuse them.
"""

from __future__ import annotations

#: [first, last + 1] of every held-out seed range, each run once for a final measurement (2026-12-25): the
#: held-out plants 3450..3469 (normal and dense: the viewpoint sources at 20 plants each, bench_viewpoints.py), the
#: held-out plants 3400..3449 and dense 3900..3929 (the rescue's rot guard alone, as shipped), 3300..3349 and
#: 3800..3829 (the dark-patch cut 0.15), 3200..3249 and 3700..3729 (the dark-patch check at 0.12), 3100..3149 and
#: 3600..3629 (the surface checks); the held-out plants 3000..3049 and dense 3500..3529 (run three times by
#: 2026-12-24), the older held-out plants 4000..4019 and 6000..6099, and the simulated camera's classifier test
#: views 9600..9699
HELD_OUT = ((3450, 3470), (3400, 3450), (3900, 3930), (3300, 3350), (3800, 3830), (3200, 3250), (3700, 3730), (3100, 3150),
            (3600, 3630), (3000, 3050), (3500, 3530), (4000, 4020), (6000, 6100), (9600, 9700))


def held_out(first: int, count: int = 1) -> bool:
    """Whether any of the plants ``first`` .. ``first + count - 1`` is held out."""
    return any(first < hi and first + count > lo for lo, hi in HELD_OUT)
