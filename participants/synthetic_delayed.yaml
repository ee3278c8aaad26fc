# Five synthetic humans who react 0.2 s late (the key case of the delay study), for the networked delay proof
# (protocols/delay_proof.yaml, chronos-sim netdelay). Natural frequencies: five of Alderisio et al.
# 2017 group 1's (its slow member 2.9433 included, so the group does not lock by itself); ring,
# per-edge gain c / N = 1.25 / 5 (the avatar's edges too, as in group 1's simulations).
name: synthetic_delayed
description: >-
  Five synthetic humans in a ring, visuomotor reaction delay 0.2 s (jitter 0.02 s), natural
  frequencies from Alderisio 2017 group 1, per-step frequency jitter 0.3 rad/s, asymmetric
  half-cycle amplitudes, motor noise. chronos-sim netdelay --delays overrides the delay.
source: chronos-py (made up for the networked delay proof; frequencies from Alderisio et al. 2017 group 1)
n_humans: 5
graph: {kind: ring}
coupling: {c: 1.25, normalization: group_size}
frequencies:
  kind: fixed
  means: [4.2568, 4.3143, 4.6691, 2.9433, 4.2184]   # rad/s
frequency_jitter_std: 0.3
initial_phases: {kind: uniform, low: 0.7853981633974483, high: 2.356194490192345}
humans:
  - {amplitude_pos: 3.2, amplitude_neg: 2.8, reaction_delay_s: 0.2, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 2.7, amplitude_neg: 3.0, reaction_delay_s: 0.2, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 3.5, amplitude_neg: 3.1, reaction_delay_s: 0.2, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 2.9, amplitude_neg: 2.6, reaction_delay_s: 0.2, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
  - {amplitude_pos: 3.0, amplitude_neg: 3.3, reaction_delay_s: 0.2, reaction_delay_jitter_s: 0.02, motor_noise_std: 0.05}
