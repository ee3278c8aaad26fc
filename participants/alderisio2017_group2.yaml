# Alderisio et al. 2017, group 2 (7 people), as in the paper authors' own simulations (docs/model.md §8).
name: alderisio2017_group2
description: >-
  Seven people in a ring; per-edge gain c/N = 4.40/7 (the avatar's edges too). omega_i(k) is drawn
  every step from N(mean_i, std^2); the paper does not give the variances, so std is a parameter.
source: Alderisio, Fiore, Salesse, Bardy, di Bernardo (2017), Interaction patterns and individual dynamics shape the way we move in synchrony, group 2
n_humans: 7
graph: {kind: ring}
coupling: {c: 4.40, normalization: group_size}
frequencies:
  kind: fixed
  means: [2.7151, 2.9299, 4.0344, 2.1476, 3.9117, 3.7429, 3.2827]   # rad/s
frequency_jitter_std: 0.3   # rad/s, per-step Gaussian std (not in the paper; our choice)
initial_phases: {kind: constant, value: 1.5707963267948966}   # pi/2
