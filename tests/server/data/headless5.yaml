# Five synthetic humans for the headless agreement test (not from the literature).
name: headless5
description: >-
  Ring of five, coupling c = 0.6 per participant split over what each sees (degree), spread-out
  initial phases so that the group synchronizes during the trial (r_net mid-range, sensitive to
  the coupling path), per-step jitter, reaction delays, asymmetric strokes, motor noise.
source: chronos-py tests
n_humans: 5
graph: {kind: ring}
coupling: {c: 0.6, normalization: degree}
frequencies: {kind: fixed, means: [3.4, 4.6, 3.8, 4.4, 4.0]}
frequency_jitter_std: 0.3
initial_phases: {kind: uniform, low: 0.0, high: 3.14159}
humans:
  - {amplitude_pos: 3.2, amplitude_neg: 2.8, reaction_delay_s: 0.10, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 2.9, amplitude_neg: 3.1, reaction_delay_s: 0.15, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 3.4, amplitude_neg: 3.0, reaction_delay_s: 0.20, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 3.0, amplitude_neg: 2.6, reaction_delay_s: 0.12, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 3.1, amplitude_neg: 3.3, reaction_delay_s: 0.18, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
