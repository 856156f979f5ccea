"""pss_eval.executor: affinity keys pin units to one local worker, the rest balance by cost."""

from __future__ import annotations

import os

from pss_eval.executor import LocalExecutor


def _pid(x: int, q) -> tuple[int, int]:
    return x, os.getpid()


def test_units_with_one_affinity_key_run_in_one_process() -> None:
    ex = LocalExecutor(2)
    try:
        hs = [ex.submit(_pid, i, affinity="clean" if i % 2 == 0 else f"fault{i}", cost=1.0 if i < 2 else 0.25)
              for i in range(6)]
        res = [ex.result(h) for h in hs]
    finally:
        ex.close()
    pids = {x: pid for x, pid in res}
    # every "clean" unit ran in the process of the first one
    assert len({pids[i] for i in (0, 2, 4)}) == 1
    # the first two keys went to different workers (least estimated work first)
    assert ex.placement[0][1] != ex.placement[1][1]
    # keys first seen later go to the worker with the least estimated work at that moment
    assert ex.placement[3] == ("fault3", 1)  # loads then: worker 0 1.25, worker 1 1.0
    assert ex.placement[5] == ("fault5", 1)  # loads then: worker 0 1.5, worker 1 1.25
    assert pids[1] != pids[0] and pids[3] == pids[5] == pids[1]
