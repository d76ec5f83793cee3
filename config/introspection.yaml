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
  score_lead: null            # s or null (the whole window): the class models score the window from
                              # t - score_lead on, given the rows before -- the anomaly, not the skill that
                              # ran before it. Measured (docs/introspection.md, "Scored rows"): 0.5 s gains
                              # offline (loop-recorded windows, cross-fitted: 76.0 -> 82.7 %; real
                              # recordings 83.6 -> 90.7 %, where `evaluate real` uses it) but loses inside
                              # the recovery loop on held-out seeds 2-3 (AC 67/69 -> 62/69), so null here

detector:                     # the per-node forward-gradient detectors (introspection/detector.py)
  rule: paper                 # threshold: paper = grad_min - range/2 over the nominal runs; quantile = q 1e-3 - IQR
  warmup: 5                   # steps ignored at the start of a node (the filter is still settling)
  gradient_window: 0.1        # s over which the forward gradient is averaged (0 = one step, the paper's)
  # true: a flag the critic resumed as a false alarm (the classifier's FP class) re-applies the
  # paper's rule with that execution as one more nominal run -- the node's grad_min becomes the
  # flag's score -- until another node runs, so the same dip does not halt the task by repetition
  # (docs/recovery.md, "False alarms that repeat"); needs the bundle's gradient_range (paper rule)
  relax_on_false_alarm: true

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
  # dead-sensor handling but no contamination (since 2026-12-25 the estimator's default too,
  # measured on the real recordings: docs/realdata.md, "The outlier floor"); the class models
  # here keep a contamination of 1e-4 (class_overrides below), which protects a window's score
  # from one bad reading -- the setting every figure of this bundle was measured with.
  detector_overrides: {outlier_rate: 0.0}
  # Class models are sticky HDP-HMMs with Gaussian (not VAR(1)) emissions.  Measured on the
  # evaluation's windows (docs/introspection.md, "Class models"): VAR(1) class models fitted on
  # 7-33 windows of 200 Hz zero-order-held data learn mostly the resampling's innovation pattern,
  # and the class with the most windows (HC) out-scores the others on nearly every window (63 %
  # accuracy, seed 0); Gaussian emissions score the levels that tell the classes apart (93 %).
  # Issue 12: with the first-difference prior VAR(1) class models win offline (93.6 % vs 84.9 %
  # calibrated on the loop-recorded windows, bench/class_model_crossfit.py; 94.5 % vs 83.1 % as
  # the fixture's classes) and on the real recordings (83.6 % vs 56.0 %), but inside the recovery
  # loop they read an empty hand during place (an object slipped out unflagged during
  # move-to-box) as a false alarm -- a VAR(1) state cannot see a level that is wrong throughout --
  # and the critic resumed it until the round cap halted the task (Exp. 3 seed 2: 70/72; the
  # Gaussian classes 72/72 in the same world; docs/recovery.md).  Kept Gaussian
  # here; `obs: ar1, n_states: 10` is the measured alternative.
  # A class window holds the skill's nominal motion before and after the anomaly, and a class
  # like HC spans every skill: with the K = 10 truncation every class but NO used all 10 states.
  # K = 20: on cross-fitted *training* windows of the 200-trial evaluation
  # (bench/class_model_crossfit.py, seeds 0 and 1 x 2 fold seeds) the calibrated held-out
  # accuracy is 96.3 % with K = 20, 95.2 % with K = 10 and 94.1 % with a finite K = 5 HMM (plain
  # arg-max 94.3 / 94.5 / 87.1 %): within the noise of 135 windows, but the same direction on
  # both seeds.  Twice the training time of K = 10.
  class_overrides: {obs: gauss, n_states: 20, outlier_rate: 1.0e-4}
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
