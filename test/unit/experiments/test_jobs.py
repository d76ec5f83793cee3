"""experiments.jobs: content keys, the file cache, resuming after a failure, progress."""

import io
import json
import os

import pytest

from smach_recovery.errors import DataError
from smach_recovery.experiments.jobs import Job, Progress, digest_path, run_jobs
from smach_recovery.experiments.recovery_eval import wilson

WILSON = "smach_recovery.experiments.recovery_eval:wilson"


def test_a_jobs_key_is_its_function_and_arguments_not_its_label():
    a = Job(WILSON, {"k": 3, "n": 10}, label="a")
    assert a.key == Job(WILSON, {"n": 10, "k": 3}, label="b").key
    assert a.key != Job(WILSON, {"k": 4, "n": 10}).key
    with pytest.raises(DataError, match="module:function"):
        Job("wilson", {})
    with pytest.raises(DataError, match="plain JSON"):
        Job(WILSON, {"k": object()})


def test_digest_follows_contents_and_names(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x.json").write_text("1")
    first = digest_path(tmp_path / "d")
    (tmp_path / "d" / "x.json").write_text("2")
    assert digest_path(tmp_path / "d") != first
    with pytest.raises(DataError, match="no such file"):
        digest_path(tmp_path / "missing")


def test_results_are_cached_and_a_failed_run_resumes_from_its_finished_jobs(tmp_path):
    cache = tmp_path / "jobs"
    jobs = [Job(WILSON, {"k": k, "n": 10}, label=f"w{k}") for k in range(4)]
    bad = Job(WILSON, {"k": "one", "n": 2}, label="bad")       # "one" / 2: TypeError
    with pytest.raises(TypeError):
        run_jobs(jobs + [bad], cache, workers=1, progress=Progress(5, stream=io.StringIO()))
    stored = sorted(p.name for p in cache.rglob("*.json"))
    assert len(stored) == 4                                    # the four before the failure stayed
    results, info = run_jobs(jobs, cache, workers=1, progress=Progress(4, stream=io.StringIO()))
    assert (info["cached"], info["ran"]) == (4, 0)
    assert results == [wilson(k, 10) for k in range(4)]
    record = json.loads(next(cache.rglob("*.json")).read_text())
    assert set(record) >= {"key", "fn", "args", "result", "seconds", "where"}
    # a duplicated job runs once; a broken cache file is simply run again
    path = cache / jobs[0].key[:2] / f"{jobs[0].key}.json"
    path.write_text("{broken")
    results, info = run_jobs(jobs + jobs[:1], cache, workers=2, progress=Progress(5, stream=io.StringIO()))
    assert (info["cached"], info["ran"]) == (3, 2) and results[-1] == results[0]
    assert info["executor"] == "local"


def test_progress_shows_counts_and_eta():
    out = io.StringIO()
    t = [0.0]
    p = Progress(4, "trials", cached=1, stream=out, every=1, clock=lambda: t[0])
    p.start()
    t[0] = 10.0
    p.step()
    t[0] = 20.0
    p.step()
    lines = out.getvalue().splitlines()
    assert "0/4" not in lines[0] and "1/4 trials (1 cached)" in lines[0]
    assert "2/4 trials" in lines[1] and "ETA 0m20s" in lines[1]
    assert "3/4 trials" in lines[2] and "ETA 0m10s" in lines[2]


# Debian's distributed 2022.12 on tornado 6.2 / Python 3.11 warns inside Client() (not our code)
DASK_LOOP_WARNING = "ignore:make_current is deprecated:DeprecationWarning"


@pytest.mark.filterwarnings(DASK_LOOP_WARNING)
def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    with pytest.raises(DataError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_jobs([Job(WILSON, {"k": 1, "n": 2})], tmp_path, scheduler="tcp://127.0.0.1:9",
                 connect_timeout=2.0, progress=Progress(1, stream=io.StringIO()))
    assert os.path.isdir(tmp_path)
