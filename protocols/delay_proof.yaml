# Networked proof of the delay-compensating avatar: a CA against the naive avatar and no avatar (P), with humans who
# react late (run with chronos-server --synthetic 5 --synthetic-profile synthetic_delayed.yaml, or
# chronos-sim netdelay, which also writes the statistics). Ring of five, an avatar added and seen by
# everyone; the avatar's edges carry c / N = 1.25 / 5 like the humans' (group_size). 10 trials per
# condition in a seeded random order, 20 s trials, short countdown and rest, no questionnaire.
# Field reference: docs/protocols.md.
version: 1
name: delay_proof
description: >-
  P, CA, NA x10 each in seeded random order, 20 s trials (networked delay proof).
participants: 5
seed: 20261210
timing:
  trial_s: 20
  countdown_s: 1
  rest_s: 0.5
  wait_timeout_s: 60
replaced_behaviour: rest
participant_loss: continue

graphs:
  ring: {kind: ring}

policies:
  ca: {file: ca_dqn_lead.pt}

avatars:
  ca: {kind: ca, policy: ca, coupling: 1.25, coupling_normalization: group_size}
  naive: {kind: naive, coefficient: 0.25, coupling: 1.25, coupling_normalization: group_size}

conditions:
  P:  {graph: ring, questionnaire: false}
  CA: {graph: ring, avatar: ca, attach: all, questionnaire: false}
  NA: {graph: ring, avatar: naive, attach: all, questionnaire: false}

blocks:
  - conditions: [P, CA, NA]
    repeats: 10
    order: shuffled
