#!/usr/bin/env python3
"""CPU cost of the streaming feature path at the mock Baxter's raw rates.

Feeds ``--seconds`` of synthetic data (1 kHz wrench, 1 kHz tactile 2x28, 100 Hz
endpoint) into :class:`FeatureStream` in chunks of ``--chunk-ms`` and reports the
process CPU time as a percentage of one core relative to the data duration
(the budget is <= 10 %).  ``--redis-port P`` also writes every row into a
:class:`RedisFeatureBuffer` on a running local redis-server.

    PYTHONPATH=src /usr/bin/python3 bench/features_throughput.py [--seconds 60] [--chunk-ms 10]
"""

import argparse
import json
import time

import numpy as np

from smach_recovery.introspection import FeatureSpec, FeatureStream, RedisFeatureBuffer, compute_features


def synthetic(seconds, seed):
    rng = np.random.default_rng(seed)
    n_raw, n_ep = int(seconds * 1000), int(seconds * 100)
    return {
        "tw": np.arange(n_raw) / 1000.0, "W": rng.normal(size=(n_raw, 6)),
        "tt": np.arange(n_raw) / 1000.0, "T": rng.gamma(2.0, 1.0, size=(n_raw, 2, 28)),
        "te": np.arange(n_ep) / 100.0, "P": rng.normal(size=(n_ep, 7)), "V": rng.normal(size=(n_ep, 6)),
        "E": rng.normal(size=(n_ep, 6)),
    }


def run_stream(d, spec, seconds, chunk_ms, buffer=None):
    fs = FeatureStream(spec)
    raw_step, ep_step = chunk_ms, max(chunk_ms // 10, 1)
    n_chunks = int(seconds * 1000) // chunk_ms
    rows = 0
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for c in range(n_chunks):
        a, b = c * raw_step, (c + 1) * raw_step
        e0, e1 = c * ep_step, (c + 1) * ep_step
        fs.push_wrench(d["tw"][a:b], d["W"][a:b])
        fs.push_tactile(d["tt"][a:b], d["T"][a:b])
        fs.push_endpoint(d["te"][e0:e1], d["P"][e0:e1], d["V"][e0:e1], d["E"][e0:e1])
        out = fs.poll()
        rows += len(out.t)
        if buffer is not None and len(out.t):
            buffer.write(out.t, out.X, 1)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    return {"chunks": n_chunks, "rows": rows, "cpu_s": cpu, "wall_s": wall,
            "cpu_percent_of_one_core": 100.0 * cpu / seconds, "us_per_chunk": 1e6 * cpu / n_chunks}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--chunk-ms", type=int, default=10)
    p.add_argument("--rate", type=float, default=None, help="feature rate, Hz (default: config/introspection.yaml)")
    p.add_argument("--smooth", action="store_true", help="raw_average wrench/tactile 5, output_average 5")
    p.add_argument("--redis-port", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    spec = FeatureSpec(rate=args.rate, raw_average={"wrench": 5, "tactile": 5} if args.smooth else {},
                       output_average=5 if args.smooth else 1)
    d = synthetic(args.seconds, args.seed)
    buffer = None
    if args.redis_port is not None:
        buffer = RedisFeatureBuffer(spec.dim, key="bench:features", port=args.redis_port,
                                    feature_names=spec.feature_names)
    report = {"spec": {"rate": spec.rate, "dim": spec.dim, "smooth": args.smooth},
              "seconds_of_data": args.seconds, "chunk_ms": args.chunk_ms,
              "stream": run_stream(d, spec, args.seconds, args.chunk_ms, buffer)}
    if buffer is not None:
        report["redis"] = dict(buffer.stats)
    cpu0 = time.process_time()
    out = compute_features(spec, wrench=(d["tw"], d["W"]), tactile=(d["tt"], d["T"]),
                           endpoint=(d["te"], d["P"], d["V"], d["E"]))
    cpu = time.process_time() - cpu0
    report["batch"] = {"rows": len(out.t), "cpu_s": cpu, "x_realtime": args.seconds / max(cpu, 1e-9)}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
