# Base of the paper's robustness figure: 5 humans in a ring, omega_i ~ U[4 - d, 4 + d], theta(0) = pi/2.
name: ring5_uniform_4pm0.6
description: >-
  Five humans in a ring, constant natural frequencies drawn once per simulation from U[3.4, 4.6];
  the robustness study overrides c and the spread d. Gain c on every edge (normalization none).
source: the paper, Fig. robustness
n_humans: 5
graph: {kind: ring}
coupling: {c: 1.0, normalization: none}
frequencies: {kind: uniform, low: 3.4, high: 4.6}
frequency_jitter_std: 0.0
initial_phases: {kind: constant, value: 1.5707963267948966}
