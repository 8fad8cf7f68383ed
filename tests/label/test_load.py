"""Load: two processes writing 500 labels each while the web page's API writes too lose no event and
duplicate none, and every event's previous value is the value before it."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path
from urllib.request import Request, urlopen

import pytest

from workbench.label import LabelDesk, LabelServer
from workbench.store import Store

WORKER = Path(__file__).with_name("label_worker.py")
N_PER_PROCESS = 500


def post(url: str, body: dict[str, object]) -> dict[str, object]:
    req = Request(url, data=json.dumps(body).encode(), method="POST",
                  headers={"Content-Type": "application/json"})
    with urlopen(req, timeout=60) as resp:
        return json.load(resp)  # type: ignore[no-any-return]


@pytest.mark.slow
def test_two_processes_and_the_web_page_writing_at_once_lose_and_duplicate_nothing(store_root: Path) -> None:
    desk = LabelDesk(Store.open(store_root))
    runs = [r.run_id for r in desk.runs()]
    with LabelServer(desk, author="web").start() as server:
        workers = [subprocess.Popen([sys.executable, str(WORKER), str(store_root), str(k), str(N_PER_PROCESS),
                                     *runs], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                   for k in range(2)]
        n_web = replays = 0
        while any(w.poll() is None for w in workers) or n_web < 50:
            run_id = runs[n_web % len(runs)]
            body = {"set": {"note": f"web-{n_web}"}, "request_id": f"req-{n_web}"}
            first = post(f"{server.url}api/runs/{run_id}/labels", body)
            assert len(first["written"]) == 1  # type: ignore[arg-type]
            if n_web % 10 == 0:  # a retried request (same request id) must not write again
                assert post(f"{server.url}api/runs/{run_id}/labels", body)["replayed"] is True
                replays += 1
            n_web += 1
        for w in workers:
            out, err = w.communicate(timeout=120)
            assert w.returncode == 0, err
            assert out.strip() == "done"

    events = desk.history()
    expected = [f"p{k}-{i}" for k in range(2) for i in range(N_PER_PROCESS)]
    expected += [f"web-{j}" for j in range(n_web)]
    counts = Counter(e.value for e in events)
    assert set(counts) == set(expected)  # nothing lost
    assert max(counts.values()) == 1  # nothing duplicated (retries included)
    assert [e.id for e in events] == list(range(1, len(expected) + 1))
    assert len({e.batch_id for e in events}) == len(events)
    for run_id in runs:  # every write saw the value the one before it left
        chain = [e for e in events if e.run_id == run_id]
        assert [e.previous for e in chain] == [None] + [e.value for e in chain[:-1]]
    assert Counter(e.author for e in events) == {"proc0": N_PER_PROCESS, "proc1": N_PER_PROCESS, "web": n_web}
    assert replays >= 5
    process_ids = [e.id for e in events if e.author != "web"]
    assert any(min(process_ids) < e.id < max(process_ids) for e in events if e.author == "web")  # interleaved
    print(f"{len(events)} events: 2 x {N_PER_PROCESS} from processes, {n_web} from the web API "
          f"({replays} retried requests not applied twice)")
