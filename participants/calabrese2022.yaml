# Calabrese et al. 2022 (5 people), as in the paper authors' own simulations (docs/model.md §8).
name: calabrese2022
description: >-
  Five people in a ring; gain c = 1.6 on every edge, not normalized (the avatar's edges too).
  omega_i(k) is drawn every step from N(mean_i, std^2); std is a parameter (not in the paper).
source: Calabrese, Lombardi, Bardy, di Bernardo (2022), Modeling frequency reduction in human groups performing a joint oscillatory task
n_humans: 5
graph: {kind: ring}
coupling: {c: 1.6, normalization: none}
frequencies:
  kind: fixed
  means: [3.04, 6.36, 3.34, 9.91, 5.21]   # rad/s
frequency_jitter_std: 0.3   # rad/s, per-step Gaussian std (not in the paper; our choice)
initial_phases: {kind: constant, value: 1.5707963267948966}   # pi/2
