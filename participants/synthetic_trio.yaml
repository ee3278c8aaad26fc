# Three synthetic humans for headless sessions (chronos-synth): asymmetric strokes, reaction delays.
name: synthetic_trio
description: >-
  Illustrative synthetic participants (not from the literature): natural frequencies near the
  training range, visuomotor delays 0.1-0.3 s, asymmetric half-cycle amplitudes, motor noise.
source: chronos-py (made up for tests and demos)
n_humans: 3
graph: {kind: complete}
coupling: {c: 1.25, normalization: degree}
frequencies: {kind: fixed, means: [3.8, 4.2, 4.5]}
frequency_jitter_std: 0.3
initial_phases: {kind: uniform, low: 0.7853981633974483, high: 2.356194490192345}
humans:
  - {amplitude_pos: 3.2, amplitude_neg: 2.7, reaction_delay_s: 0.10, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 2.5, amplitude_neg: 2.9, reaction_delay_s: 0.20, reaction_delay_jitter_s: 0.03, motor_noise_std: 0.08}
  - {amplitude_pos: 3.6, amplitude_neg: 3.0, reaction_delay_s: 0.30, reaction_delay_jitter_s: 0.05, motor_noise_std: 0.05}
