# The paper's experiment (Sec. "Preliminary experimental validation"): five humans, Solo x 5 first
# to estimate each participant's natural frequency, then P, CA, NA, CA-RC and CA-RF x 5 each,
# all 25 mixed in a seeded random order; 30 s trials, 5 s countdown, rest between trials, ring
# graph; after every interactive trial each participant is asked which ball was the avatar.
# Field reference: docs/protocols.md.
version: 1
name: five_conditions
description: >-
  Solo x5, then P, CA, NA, CA-RC, CA-RF x5 each in seeded random order (paper, Sec. 5).
participants: 5
seed: 20240607
timing:
  trial_s: 30
  countdown_s: 5
  rest_s: 10
  wait_timeout_s: null        # wait for all five participants as long as it takes
questionnaire:
  text: "Do you think a virtual player played with you? If so, click its ball; otherwise click none."
  none_label: none
  timeout_s: 30
replaced_behaviour: rest      # the participant the avatar replaces is asked to rest ("alone": moves alone)
participant_loss: continue    # a participant who drops mid-trial: the trial goes on (recorded as such)
participant_fields: [age, handedness]   # entered per participant before the first trial (recorded only)

graphs:
  ring: {kind: ring}
  none: {kind: solo}

policies:
  ca: {file: ca_dqn_lead.pt}  # bundled policies/ca_dqn_lead.pt, the default CA (or a path relative to this file); docs/policies.md

avatars:
  ca:
    kind: ca
    policy: ca
    coupling: 1.25
    coupling_normalization: degree   # the deployed avatar's c / (number of its neighbours)
  naive:
    kind: naive
    coefficient: 0.25                # omega_a(k) = 0.25 omega_a(k-1) + 0.75 mean_j dtheta_j/dt
    coupling: 1.25
    coupling_normalization: degree

conditions:
  Solo:  {graph: none, questionnaire: false, estimates_frequency: true}
  P:     {graph: ring}
  CA:    {graph: ring, avatar: ca, attach: all}
  NA:    {graph: ring, avatar: naive, attach: all}
  CA-RC: {graph: ring, avatar: ca, replace: closest}
  CA-RF: {graph: ring, avatar: ca, replace: farthest}

blocks:
  - conditions: [Solo]
    repeats: 5
    order: fixed
  - conditions: [P, CA, NA, CA-RC, CA-RF]
    repeats: 5
    order: shuffled
