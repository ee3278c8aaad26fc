# Alderisio et al. 2017, group 1 (7 people), as in the paper authors' own simulations (docs/model.md §8).
name: alderisio2017_group1
description: >-
  Seven people in a ring; per-edge gain c/N = 1.25/7 (the avatar's edges too). omega_i(k) is drawn
  every step from N(mean_i, std^2); the paper does not give the variances, so std is a parameter.
source: Alderisio, Fiore, Salesse, Bardy, di Bernardo (2017), Interaction patterns and individual dynamics shape the way we move in synchrony, group 1
n_humans: 7
graph: {kind: ring}
coupling: {c: 1.25, normalization: group_size}
frequencies:
  kind: fixed
  means: [4.2568, 4.3143, 4.6691, 4.2951, 4.3623, 2.9433, 4.2184]   # rad/s
frequency_jitter_std: 0.3   # rad/s, per-step Gaussian std (not in the paper; our choice)
initial_phases: {kind: constant, value: 1.5707963267948966}   # pi/2
