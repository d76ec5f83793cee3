"""Independent seeded jobs, cached as files by content, run in local processes or on a Dask cluster.

A :class:`Job` is a function named by its import path (``"package.module:function"``) and plain
JSON arguments; its result must be JSON too.  Its cache key is the SHA-256 of the canonical JSON
of both (and :data:`JOB_FORMAT`), so a job is re-run exactly when what it computes from changes
-- arguments that name files carry a digest of those files' contents (:func:`digest_path`).

:func:`run_jobs` loads every job whose result file is in the cache and runs the others

* in ``workers`` local processes (``spawn``: a clean interpreter per worker, nothing inherited
  from the caller's threads), in this process for ``workers == 1``; or
* on a running Dask distributed cluster (``scheduler="tcp://HOST:PORT"``; Debian's
  ``python3-distributed``): each job is one task named by its key; the workers need this package
  importable, not the cache directory -- results come back to the caller, which writes them.

Jobs may share one large read-only input (``run_jobs(..., shared=data)``: e.g. the windows a
sweep fits models on): it is not part of every job's arguments -- the caller puts its digest into
them, so the keys still follow the data -- and it reaches each job as the keyword ``shared``:
once per worker process (the pool's initializer), scattered once to every Dask worker.

Each finished job is written at once (atomically: ``io.write_json``), so a killed run resumes
from the jobs it finished.  A result goes through one JSON round trip before it is used or
written, so a job's result is the same object whether it ran here, in a worker process, on the
cluster or came from the cache.  :class:`Progress` prints counts, rate and ETA.
"""

import hashlib
import importlib
import json
import os
import sys
import time
from dataclasses import dataclass, field

from ..errors import DataError, ModelFileError
from ..io import read_json, write_json

__all__ = ["Job", "run_jobs", "digest_path", "Progress", "JOB_FORMAT", "execute"]

#: part of every key: bump when the cache layout or the result wrapping changes
JOB_FORMAT = 1


def _canonical(obj):
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class Job:
    """``fn(**args)`` with ``fn`` = ``"module:function"``; ``label`` is for people (not in the key)."""

    fn: str
    args: dict = field(default_factory=dict)
    label: str = ""

    def __post_init__(self):
        if not isinstance(self.fn, str) or ":" not in self.fn:
            raise DataError(f"a job's fn must be 'module:function', got {self.fn!r}")
        try:
            _canonical(self.args)
        except (TypeError, ValueError) as exc:
            raise DataError(f"job {self.label or self.fn}: arguments must be plain JSON ({exc})") from None

    @property
    def key(self):
        return hashlib.sha256(_canonical({"fn": self.fn, "args": self.args, "format": JOB_FORMAT})
                              .encode()).hexdigest()


def digest_path(path):
    """SHA-256 over a file's or a directory tree's relative names and contents (sorted): what a
    job computed from a skills library or a model bundle."""
    path = os.path.abspath(os.fspath(path))
    if not os.path.exists(path):
        raise DataError(f"cannot digest {path}: no such file or directory")
    h = hashlib.sha256()
    if os.path.isfile(path):
        files = [(os.path.basename(path), path)]
    else:
        files = []
        for root, dirs, names in os.walk(path):
            dirs.sort()
            for n in sorted(names):
                full = os.path.join(root, n)
                files.append((os.path.relpath(full, path), full))
    for rel, full in files:
        h.update(rel.encode() + b"\0")
        with open(full, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        h.update(b"\0")
    return h.hexdigest()


def execute(fn, args):
    """Import ``fn`` and call it (what a worker runs); the result after one JSON round trip."""
    module, _, name = fn.partition(":")
    func = getattr(importlib.import_module(module), name)
    return json.loads(_canonical(func(**args)))


_SHARED = None          # the shared input of this worker process (see the module docs)


def _set_shared(data):
    global _SHARED
    _SHARED = data


def _execute_star(item, shared=None):
    fn, args = item
    t0 = time.perf_counter()
    if shared is None:
        shared = _SHARED
    kwargs = dict(args, shared=shared) if shared is not None else args
    return execute(fn, kwargs), time.perf_counter() - t0


class Progress:
    """``done/total`` jobs with cached count, rate and ETA, on ``stream`` (a terminal line that
    redraws itself, else one line every ``every`` jobs and at the end)."""

    def __init__(self, total, what="jobs", cached=0, stream=None, every=10, clock=time.monotonic):
        self.total, self.what, self.cached = int(total), what, int(cached)
        self.stream = stream if stream is not None else sys.stderr
        self.every = int(every)
        self.clock = clock
        self.t0 = clock()
        self.done = self.cached
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def line(self):
        ran = self.done - self.cached
        elapsed = self.clock() - self.t0
        left = self.total - self.done
        eta = "--" if ran == 0 else _hms(elapsed / ran * left)
        pct = 100.0 * self.done / self.total if self.total else 100.0
        width = 24
        bar = "#" * int(width * pct / 100) + "." * (width - int(width * pct / 100))
        return (f"[{bar}] {self.done}/{self.total} {self.what} ({self.cached} cached) {pct:3.0f} %  "
                f"elapsed {_hms(elapsed)}  ETA {eta}")

    def step(self, n=1):
        self.done += n
        if self.tty:
            self.stream.write("\r" + self.line())
            if self.done >= self.total:
                self.stream.write("\n")
        elif (self.done - self.cached) % self.every == 0 or self.done >= self.total:
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def start(self):
        if self.total:
            self.stream.write(self.line() + ("\r" if self.tty else "\n"))
            self.stream.flush()


def _hms(seconds):
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


def _cache_path(cache_dir, key):
    return os.path.join(cache_dir, key[:2], f"{key}.json")


def _load_cached(cache_dir, job):
    path = _cache_path(cache_dir, job.key)
    if not os.path.exists(path):
        return None
    try:
        data = read_json(path, "job result")
    except ModelFileError:
        return None                      # unreadable: run it again (the write is atomic, so rare)
    if not isinstance(data, dict) or data.get("key") != job.key or "result" not in data:
        return None
    return data


def _store(cache_dir, job, result, seconds, where):
    write_json(_cache_path(cache_dir, job.key), {"key": job.key, "fn": job.fn, "args": job.args,
                                                 "label": job.label, "seconds": round(float(seconds), 3),
                                                 "where": where, "result": result})


def run_jobs(jobs, cache_dir, workers=2, scheduler=None, progress=None, what="jobs", connect_timeout=30.0,
             shared=None, stream=None):
    """The results of ``jobs`` (a list, in its order), from ``cache_dir`` or run (module docs).

    Returns ``(results, info)``: ``info`` holds planned / cached / ran counts, the executor and
    the seconds every job took (``job_seconds``, keyed by label or key).  A job that raises
    stops the run with its error (the jobs finished before it stay cached)."""
    jobs = list(jobs)
    os.makedirs(cache_dir, exist_ok=True)
    results, seconds = [None] * len(jobs), {}
    todo = []
    by_key = {}
    for i, job in enumerate(jobs):
        hit = _load_cached(cache_dir, job)
        if hit is not None:
            results[i] = hit["result"]
            seconds[job.label or job.key] = hit.get("seconds")
        elif job.key in by_key:
            by_key[job.key].append(i)
        else:
            by_key[job.key] = [i]
            todo.append(job)
    cached = sum(r is not None for r in results)
    prog = progress if progress is not None else Progress(len(jobs), what, cached, stream=stream)
    prog.start()

    def finished(job, result, secs, where):
        _store(cache_dir, job, result, secs, where)
        for i in by_key[job.key]:
            results[i] = result
        seconds[job.label or job.key] = round(float(secs), 3)
        prog.step(len(by_key[job.key]))

    executor = "local" if scheduler is None else f"dask {scheduler}"
    if todo and scheduler is not None:
        _run_dask(todo, scheduler, finished, connect_timeout, shared)
    elif todo and int(workers) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(min(int(workers), len(todo)), mp_context=mp.get_context("spawn"),
                                 initializer=_set_shared, initargs=(shared,)) as pool:
            futures = {pool.submit(_execute_star, (j.fn, j.args)): j for j in todo}
            for fut in as_completed(futures):
                result, secs = fut.result()
                finished(futures[fut], result, secs, "local process")
    else:
        for j in todo:
            result, secs = _execute_star((j.fn, j.args), shared)
            finished(j, result, secs, "this process")
    info = {"planned": len(jobs), "cached": cached, "ran": len(jobs) - cached, "executor": executor,
            "workers": None if scheduler is not None else int(workers), "job_seconds": seconds}
    return results, info


def _run_dask(todo, scheduler, finished, connect_timeout, shared=None):
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise DataError(f"--scheduler needs Dask distributed (Debian python3-distributed): {exc}") from None
    try:
        client = Client(scheduler, timeout=float(connect_timeout))
    except (OSError, TimeoutError) as exc:
        raise DataError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    try:
        data = client.scatter([shared], broadcast=True)[0] if shared is not None else None
        futures = {client.submit(_execute_star, (j.fn, j.args), data, key=f"smach_recovery-{j.key}", pure=False): j
                   for j in todo}
        for fut in as_completed(list(futures)):
            result, secs = fut.result()
            finished(futures[fut], result, secs, "dask")
    finally:
        client.close()
