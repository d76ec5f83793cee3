# Online introspection (smach_recovery.introspection): the one home of its settings.
# Read through smach_recovery.introspection.settings.IntrospectionSettings (validated: a wrong key or
# value names its path).  Every consumer takes its defaults from here: `train` (flags override),
# `evaluate introspection`, `dataset extract`, the batch trials, and the feature_buffer and
# anomaly_classification nodes (launch/introspection.launch passes this file as ~settings; a
# launch <arg> / node ~param overrides one value).  Units: s, Hz.  See docs/introspection.md.

features:
  rate: 200.0                 # Hz: feature rows t_k = k / rate (the paper's stack; any rate works, the
                              # cost is linear in it).  Trained bundles record the rate of their dataset.

window:                       # the anomaly window: class models are trained on, and classify, [t - pre, t + post]
  pre: 2.0                    # s before the anomaly stamp (the paper's ±2 s)
  post: 2.0                   # s after it: the classification answer waits for it

detector:                     # the per-node forward-gradient detectors (introspection/detector.py)
  rule: paper                 # threshold: paper = grad_min - range/2 over the nominal runs; quantile = q 1e-3 - IQR
  warmup: 5                   # steps ignored at the start of a node (the filter is still settling)
  gradient_window: 0.1        # s over which the forward gradient is averaged (0 = one step, the paper's)

model:                        # the sHDP-HMMs (hmm/params.py lists every key and its range)
  # The introspection default: sticky HDP-HMMs with Gaussian emissions for the detectors and the
  # class models.  The paper's VAR(1) emissions stay available (obs: ar1); measured on
  # `evaluate introspection --compare` (docs/introspection.md) they explain a slow or sustained
  # level change (an object slipping out, an empty grasp lifted) as persistence and miss it,
  # where the Gaussian states flag the unexpected level.
  hmm: {alloc: shdp, obs: gauss, algo: memovb, n_states: 10}
  # The forward-gradient detector needs the full Gaussian penalty of an unexpected reading (the
  # paper's anomalies drive grad L to -100s..-1000s): the robust scoring's outlier contamination
  # caps every step at ~log(1/eps) and hides them.  Nominal (detector) models therefore keep the
  # dead-sensor handling but no contamination; class models keep the default contamination,
  # which protects a window's score from one bad reading.
  detector_overrides: {outlier_rate: 0.0}
  # Class models are sticky HDP-HMMs with the paper's VAR(1) emissions, K = 10 (since issue 12).
  # With the VAR(1) prior's scatter taken from one step's change (hmm prior_cov "firstdiff")
  # instead of the levels' covariance, VAR(1) class models are the better ones both on the real
  # recordings (docs/realdata.md: 83.6 % vs 56.0 % for Gaussian emissions, 5 seeds of 3-fold CV)
  # and on the mock world's loop-recorded class windows (bench/class_model_crossfit.py on the
  # seeds 0-1 loop dataset, fold seed 11: calibrated held-out accuracy 93.6 % for VAR(1) K = 10,
  # 93.2 % for K = 20, 84.9 % for the Gaussian K = 20 of before; docs/introspection.md). With the
  # levels' covariance as prior, VAR(1) class models had scored 63 % here (the class with the
  # most windows out-scored the others).
  class_overrides: {obs: ar1, n_states: 10}
  folds: 3                    # Algorithm 1's k (node models) and the class calibration's cross-fitting folds
  restarts: 1                 # fits per split
  class_fit_splits: 1         # 1: each class on all its windows (the calibration's fold fits do the same, and
                              # it is the better one on cross-fitted training windows: bench/class_model_crossfit.py
                              # --k-splits 1 3, docs/evaluation.md); `folds`: the paper's best of k splits
  detector_fit_splits: null   # null = folds: the paper's Algorithm 1
  min_nominal_runs: 7         # the paper trains every nominal model from >= 7 executions

buffer:                       # the feature_buffer node and the Redis rolling buffer
  redis_host: 127.0.0.1
  redis_port: 6379
  redis_key: "introspection:features"   # a Redis Stream
  retention: 30.0             # s kept in Redis (trimmed continuously): must exceed pre + post + max_wait; 30 s
                              # keep a flag's window while the robot holds and a restarted classifier comes back
  max_latency: 1.0            # s: a sensor that sent nothing for this long is silent; it holds its last
                              # value once the other sensors' stamps are this far past it.  0.25 s was
                              # too short on a loaded 2-core machine: one starved subscriber thread (the
                              # 100 Hz endpoint state) looked silent, its rows were held and its next
                              # sample dropped as late (bag_replay.test, 1 of 3 runs beside a CPU hog)
  loop_rate: 100.0            # Hz processing loop
  max_future: 2.0             # s a sample or skill tag may be stamped after the node's clock (later ones
                              # would block their stream until restart).  Not 0.5: under simulated time
                              # the node's clock is its last /clock message, which a starved thread reads late
  max_age: 120.0              # s it may be stamped before it (older: rejected as stale; a mock Baxter on an
                              # overloaded machine was seen 15 s behind the wall clock)

classification:               # the anomaly_classification service
  max_wait: 5.0               # s longest wait for the post-window to arrive in the buffer
  min_coverage: 0.5           # fraction of the (pre + post) * rate rows the window must hold
