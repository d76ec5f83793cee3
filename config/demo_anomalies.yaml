# The co-worker of `make demo` (merged over config/mock_baxter.yaml through the mock's ~overlay):
# a few accidental anomalies of the paper's Exp. 3 at seeded node visits, which the recovery loop
# re-enacts. Left out for now: WC (a flap left standing is persistent: it needs an adaptive node)
# and the pick descent's anomalies (node 2: HC, TC, NO), whose re-enacted descents the fixture
# detectors still flag again too often (docs/recovery.md, "Exp. 3 in the batch world").
anomalies:
  enabled: true
  scenario: random
  max_per_trial: 3
  probabilities:                  # per node visit, per class
    1: {HC: 0.2}
    2: {HC: 0.0, "NO": 0.0, TC: 0.0}
    3: {HC: 0.1, OS: 0.15}
    4: {HC: 0.2, OS: 0.0, WC: 0.0}
    5: {HC: 0.15}
