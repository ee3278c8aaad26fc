# The paper's training set-up (§4.1): 2 humans + avatar, complete graph, c = 1.25 on every edge.
name: uniform_4pm0.6
description: >-
  Two humans with constant natural frequencies drawn once per simulation from U[3.4, 4.6]
  (4 +- delta_omega, delta_omega = 0.6), initial phases from U[pi/4, 3pi/4], complete graph.
source: the paper, training of the cognitive architecture
n_humans: 2
graph: {kind: complete}
coupling: {c: 1.25, normalization: none}
frequencies: {kind: uniform, low: 3.4, high: 4.6}
frequency_jitter_std: 0.0   # constant omega_i during a simulation
initial_phases: {kind: uniform, low: 0.7853981633974483, high: 2.356194490192345}
