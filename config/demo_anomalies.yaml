# The co-worker of `make demo` (merged over config/mock_baxter.yaml through the mock's ~overlay):
# a few accidental anomalies of the paper's Exp. 3 at seeded node visits, which the recovery loop
# re-enacts. No WC: a flap left standing is persistent until taught around (adaptive nodes).
anomalies:
  enabled: true
  scenario: random
  max_per_trial: 3
  probabilities:                  # per node visit, per class
    1: {HC: 0.15}
    2: {HC: 0.1, "NO": 0.15, TC: 0.1}
    3: {HC: 0.1, OS: 0.15}
    4: {HC: 0.15, OS: 0.0, WC: 0.0}
    5: {HC: 0.1}
