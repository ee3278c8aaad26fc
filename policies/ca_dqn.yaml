# The server's default CA: the paper's input contract (ca_dqn_v1), trained to generalize.
# Reproduce: chronos-train --config policies/ca_dqn.yaml --out policies/ca_dqn.pt
# Differences from the paper's training (policies/ca_dqn_paper.yaml):
# - groups of 2-8 humans on ring or complete graphs; per-edge gain log-uniform in [0.12, 2.0] rad/s
#   (covers the literature groups' 0.18, 0.63 and 1.6), eq. (1) coupling (no normalization);
# - natural frequencies omega_i = m + h U[-1, 1] with the group centre m ~ U[2, 9] and the half-width
#   h ~ U[0.2, 2.5] rad/s; per-step jitter sigma ~ U[0.1, 0.4] and a random-walk drift of the means;
# - half of the episodes observed through Algorithm 1 (estimated phases from x = A cos theta);
# - 20 s episodes, 32 envs per batch, omega_a(0) ~ U[-1, 10], theta(0) ~ U[0.5, 2.6];
# - omega_a masked out of the network input (ignore_omega_input: the dynamics are invariant
#   under a common frequency shift, so omega_a alone is uninformative; this was the change that
#   made the learned law track the group in every literature group);
# - Double DQN, hard target copy every 1000 gradient steps, batch 256, epsilon 0.5 -> 0.02 over
#   the first 40 %, replay 300 000; reward r_tot^2 and gamma 0.9 as the paper.
batch_size: 256
buffer_size: 300000
double_dqn: true
env:
  coupling:
  - 0.12
  - 2.0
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
  position_amplitude:
  - 0.5
  - 2.0
  position_noise_std: 0.005
  reward: r_tot2
  theta0:
  - -3.141592653589793
  - 3.141592653589793
  omega_center:
  - 2.0
  - 9.0
  omega_spread:
  - 0.2
  - 2.5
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
learning_rate: 0.001
learning_starts: 10000
loss: mse
name: ca_dqn
num_envs: 32
seed: 7
target_update_interval: 1000
train_frequency: 1
ignore_omega_input: true
