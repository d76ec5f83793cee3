# The recovery critic (scripts/recovery_critic, launch/recovery.launch; checked by
# smach_recovery.recovery.settings.RecoverySettings).
policy_mode: sample      # sample: draw the re-enactment target from the multinomial (seeded); mode: the most chosen
seed: 0                  # the draws' numpy seed (~seed of the node overrides it)
persist_after: 2         # unresolved re-enactments of one (node, anomaly) that make it persistent: teach (the paper's 2)
max_rounds: 3            # recovery rounds of one (node, anomaly) before the critic halts (re-enact, re-enact, teach)
# node: persistent when the node's re-enactments stay unresolved persist_after times in a row
# whatever the labels (a persistent cause misread as TC once and HC once); the label seen most
# often is taught. pair: one (node, anomaly) pair unresolved persist_after times (the paper's
# rule). node is measured better under the imperfect modality (docs/recovery.md, "Persistence").
persistence: node
# After these labels a re-enactment of the node's own behaviour restarts the behaviour at its entry
# node (the grasp is lost: a re-pick re-opens the gripper and descends again); after the others it
# re-runs the current node from where the arm stopped (the paper's self-transition).
reenact_from_entry: [OS, "NO"]
# A (behaviour, anomaly) pair without a policy below: ask the operator which behaviour to re-enact
# (or to teach); the answer is learned into the policy file. reenact: re-enact its own behaviour
# without asking; halt: stop, as the paper did (Exp. 5).
no_policy: ask
# true: every re-enactment's outcome is recorded and a target that keeps failing loses weight
# (count x posterior success rate). false: the fixed table, as in the paper.
learn_outcomes: false

# The paper's table of human re-enactment choices: behaviour (1 move-to-pick, 2 pick, 3 move-to-box,
# 4 place) x anomaly -> {target behaviour: times chosen}. A pair not listed follows no_policy.
# Quote "NO": YAML 1.1 reads a bare NO as false.
policies:
  - {behavior: 1, anomaly: HC, targets: {1: 25}}
  - {behavior: 2, anomaly: HC, targets: {2: 30}}
  - {behavior: 3, anomaly: HC, targets: {3: 25}}
  - {behavior: 4, anomaly: HC, targets: {4: 25}}
  - {behavior: 2, anomaly: TC, targets: {1: 25}}
  - {behavior: 3, anomaly: TC, targets: {3: 5}}
  - {behavior: 2, anomaly: OS, targets: {2: 20, 1: 5}}
  - {behavior: 3, anomaly: OS, targets: {2: 25}}
  - {behavior: 2, anomaly: "NO", targets: {2: 24, 1: 1}}

# Pairs the paper's table lacks (its Exp. 3 never met them), so that an object lost while being
# carried or placed is re-picked -- the choice the paper's users made for (3, OS) -- instead of
# re-running a skill that needs the object. Pairs not listed anywhere follow no_policy.
extra_policies:
  - {behavior: 3, anomaly: "NO", targets: {2: 1}}
  - {behavior: 4, anomaly: OS, targets: {2: 1}}
  - {behavior: 4, anomaly: "NO", targets: {2: 1}}
