# A short version of five_conditions.yaml for the headless demo and the tests: the same six
# conditions, one short trial each (Solo first, then the other five in a seeded random order).
version: 1
name: demo
description: >-
  Demo: Solo, then P, CA, NA, CA-RC, CA-RF once each, 4 s trials (same conditions as five_conditions).
participants: 5
seed: 7
timing:
  trial_s: 4
  countdown_s: 1
  rest_s: 0.5
  wait_timeout_s: 60
questionnaire:
  text: "Do you think a virtual player played with you? If so, click its ball; otherwise click none."
  timeout_s: 5
replaced_behaviour: rest
participant_loss: continue
participant_fields: [age, handedness]

graphs:
  ring: {kind: ring}
  none: {kind: solo}

policies:
  ca: {file: ca_dqn_lead.pt}

avatars:
  ca: {kind: ca, policy: ca, coupling: 1.25, coupling_normalization: degree}
  naive: {kind: naive, coefficient: 0.25, coupling: 1.25, coupling_normalization: degree}

conditions:
  Solo:  {graph: none, questionnaire: false, estimates_frequency: true}
  P:     {graph: ring}
  CA:    {graph: ring, avatar: ca, attach: all}
  NA:    {graph: ring, avatar: naive, attach: all}
  CA-RC: {graph: ring, avatar: ca, replace: closest}
  CA-RF: {graph: ring, avatar: ca, replace: farthest}

blocks:
  - conditions: [Solo]
    repeats: 1
    order: fixed
  - conditions: [P, CA, NA, CA-RC, CA-RF]
    repeats: 1
    order: shuffled
