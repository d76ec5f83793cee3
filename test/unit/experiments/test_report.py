"""``report --quick`` end to end: on a real Dask cluster (a scheduler and two workers started here
on the loopback address) and in local processes -- killed half way and resumed -- with the same
numbers; the page, the figures and run.json."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
SEED = 1
# Debian's distributed 2022.12 on tornado 6.2 / Python 3.11 warns inside Client() (not our code)
DASK_LOOP_WARNING = "ignore:make_current is deprecated:DeprecationWarning"


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.path.join(ROOT, "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = env["OPENBLAS_NUM_THREADS"] = "1"
    return env


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-threaded workers (processes)."""
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    logs = open(tmp / "cluster.log", "w")
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--dashboard-address", ":0", "--scheduler-file", str(sched_file)],
                              env=_env(), stdout=logs, stderr=subprocess.STDOUT, start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), (tmp / "cluster.log").read_text()
        time.sleep(0.3)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
                 "--name", f"w{i}", "--local-directory", str(tmp / f"w{i}"), "--dashboard-address", ":0"],
                env=_env(), stdout=logs, stderr=subprocess.STDOUT, start_new_session=True))
        yield address, procs
    finally:
        # the workers first (a worker whose scheduler is gone retries before it exits), then the
        # scheduler; whatever has not exited after SIGTERM is killed and reaped, so no process
        # outlives the fixture (an unreaped Popen is a ResourceWarning, an error under -W error)
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(30)
        logs.close()


@pytest.fixture(scope="module")
def on_cluster(cluster, tmp_path_factory):
    import warnings
    from distributed import Client
    from smach_recovery.experiments.report import build_report

    address, _procs = cluster
    out = tmp_path_factory.mktemp("report_dask")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "make_current is deprecated", DeprecationWarning)
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            workers = len(client.scheduler_info()["workers"])
        with open(os.devnull, "w") as quiet:
            metrics, run = build_report(SEED, str(out), size="quick", scheduler=address, say=lambda m: None,
                                        progress_stream=quiet)
    return out, metrics, run, workers


@pytest.fixture(scope="module")
def local_resumed(tmp_path_factory):
    """The same report in local processes through the CLI, killed once some trials finished, then
    run again to the end."""
    out = tmp_path_factory.mktemp("report_local")
    cmd = [sys.executable, "-m", "smach_recovery", "report", "--seed", str(SEED), "--out", str(out), "--quick"]
    log = open(out.parent / "killed_run.log", "w+")
    proc = subprocess.Popen(cmd, env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "jobs").rglob("*.json"))) >= 4 if (out / "jobs").exists() else False:
            break
        time.sleep(0.2)
    try:
        log.seek(0)
        assert proc.poll() is None, log.read()[-2000:]
        os.killpg(proc.pid, signal.SIGKILL)                  # the run and its worker processes
        proc.wait(30)
    finally:
        log.close()
    finished_before = len(list((out / "jobs").rglob("*.json")))
    assert not (out / "metrics.json").exists()
    done = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    return out, finished_before, done


@pytest.mark.filterwarnings(DASK_LOOP_WARNING)
def test_the_cluster_and_the_local_processes_give_the_same_report(on_cluster, local_resumed):
    out_d, metrics_d, run_d, workers = on_cluster
    out_l, finished_before, done = local_resumed
    assert workers == 2
    assert run_d["jobs"]["executor"].startswith("dask tcp://127.0.0.1:") and run_d["jobs"]["ran"] == run_d["jobs"]["planned"]
    cached = {json.loads(p.read_text())["where"] for p in (out_d / "jobs").rglob("*.json")}
    assert cached == {"dask"}
    metrics_l = json.loads((out_l / "metrics.json").read_text())
    assert metrics_l == json.loads(json.dumps(metrics_d))            # identical numbers
    run_l = json.loads((out_l / "run.json").read_text())
    assert run_l["jobs"]["cached"] >= finished_before >= 4         # resumed from the finished trials
    assert run_l["jobs"]["cached"] + run_l["jobs"]["ran"] == run_l["jobs"]["planned"] == run_d["jobs"]["planned"]
    assert run_d["jobs"]["sweeps"]["executor"].startswith("dask")      # the shared windows scattered to the workers
    assert run_l["jobs"]["windows_digest"] == run_d["jobs"]["windows_digest"]
    # the one-line summary and the progress with ETA
    assert "report: Exp. 3-6 success" in done.stdout and "mock world" in done.stdout
    assert "ETA" in done.stderr and f"/{run_l['jobs']['planned']} trials" in done.stderr


def test_the_report_page_and_its_files(local_resumed):
    out, _before, _done = local_resumed
    m = json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    page = (out / "index.html").read_text()
    assert (out / "success.png").stat().st_size > 5000
    for exp in ("Exp. 3, re-enactment, perfect classification", "Exp. 4a2, adaptation", "Overall, Exp. 3-6",
                "Exp. 1 inside the Exp. 3 runs", "mock world"):
        assert exp in page
    # every rate on the page is the run's: the overall row as metrics.json has it
    o = m["overall"]["perfect"]
    assert f"{100 * o['rate']:.1f} % ({o['k']}/{o['n']})" in page
    assert o["paper"] == 96.33 and len(o["ci95"]) == 2 and o["verdict"]
    assert m["exp3"]["perfect"]["total"]["n"] + m["adaptation"]["4a2"]["perfect"]["n"] == o["n"]
    assert set(m["exp1"]["overall"]) >= {"accuracy", "precision", "recall"}
    assert sorted(m["exp1"]["adaptive"]) == ["4a2 imperfect", "4a2 perfect"]     # Exp. 1 on the adaptive node
    assert sum(c["n"] for c in m["exp2"]["per_node"].values()) == m["exp2"]["accuracy"]["n"]
    # the sweeps: Exp. 7 on the 2 x 2 grid, Exp. 2's four methods at two fractions
    assert [(c["pre"], c["post"]) for c in m["exp7"]["cells"]] == [(0.5, 0.5), (0.5, 2.0), (2.0, 0.5), (2.0, 2.0)]
    assert sorted(m["exp2_methods"]) == sorted(["sHDP-VAR-HMM memoVB", "sHDP-HMM-Gauss memoVB", "sHDP-HMM-Gauss VB",
                                                "HMM-Gauss"])
    assert m["windows"]["windows"] >= 8 and run["jobs"]["sweeps"]["planned"] == 16
    for part in ("Exp. 7, classification reactivity", "Exp. 2, inference methods"):
        assert part in page
    assert (out / "exp7_contour.png").exists() and (out / "exp2_methods.png").exists()
    # the ∇L curves: the push is flagged after its onset, the nominal execution is not flagged
    gc = m["gradient_curves"]
    assert gc["nominal"]["flag"] is None and gc["anomalous"]["flag"] >= gc["anomalous"]["onset"]
    assert min(gc["nominal"]["grad"]) > gc["threshold"] > min(gc["anomalous"]["grad"])
    assert m["grown_graph"]["adaptive_nodes"] == ["nominal_node_4_anomaly_type_WC"]
    assert (out / "gradients.png").exists() and (out / "graph.png").exists() and "The grown task graph" in page
    # run.json: the exact configuration and versions
    assert run["seed"] == SEED and run["size"] == "quick" and run["sizes"]["exp3"]["trials_per_cell"] == 1
    assert len(run["bundle"]["digest"]) == 64 and run["versions"]["mujoco"] and run["versions"]["numpy"]
    assert run["git"]["commit"] is None or len(run["git"]["commit"]) == 40
