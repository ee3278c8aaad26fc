# Experimental delay-aware CA, kind ca_dqn_hist_v1: the network sees the paper's state now, 0.1 s
# and 0.2 s ago (history_length 3, history_stride 10 steps). It does NOT meet the delay study's
# target (see docs/policies.md); it is shipped so that the second policy kind exists as a real file.
# Reproduce: chronos-train --config research/policies/ca_dqn_delay.yaml --out research/policies/ca_dqn_delay.pt
# As policies/ca_dqn.yaml except: humans' reaction delays ~ U[0, 0.3] s per human (not told to
# the avatar), group centre frequency ~ U[2.5, 6] rad/s (with 0.3 s delays and 9 rad/s groups the
# delayed coupling turns repulsive), reward r_tot2_perceived (r_tot^2 with the avatar's phase as
# the delayed humans see it).
batch_size: 256
buffer_size: 300000
double_dqn: true
env:
  coupling:
  - 0.12
  - 2.0
  delay_seconds:
  - 0.0
  - 0.3
  dt: 0.01
  episode_seconds: 20.0
  estimated_fraction: 0.5
  graphs:
  - ring
  - complete
  n_humans:
  - 2
  - 8
  normalization: none
  observation: estimated
  omega_a0:
  - -1.0
  - 10.0
  omega_bounds:
  - -15.0
  - 15.0
  omega_center:
  - 2.5
  - 6.0
  omega_drift_std:
  - 0.0
  - 0.1
  omega_jitter_std:
  - 0.0
  - 0.4
  omega_ranges:
  - - 3.4
    - 4.6
  - - 2.0
    - 5.0
  - - 2.5
    - 7.0
  - - 3.0
    - 10.0
  - - 2.0
    - 4.5
  omega_spread:
  - 0.2
  - 2.5
  position_amplitude:
  - 0.5
  - 2.0
  position_noise_std: 0.005
  reward: r_tot2_perceived
  theta0:
  - -3.141592653589793
  - 3.141592653589793
  history_length: 3
  history_stride: 10
episodes: 1024
epsilon_decay_fraction: 0.4
epsilon_end: 0.02
epsilon_start: 0.5
eval_jitter_std: 0.3
eval_seconds: 300.0
gamma: 0.9
gradient_steps: 1
hidden:
- 128
- 64
ignore_omega_input: true
learning_rate: 0.001
learning_starts: 10000
loss: mse
name: ca_dqn_delay
num_envs: 32
seed: 7
target_update_interval: 1000
train_frequency: 1
