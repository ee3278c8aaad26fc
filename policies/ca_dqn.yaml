# The server's default CA: paper contract (ca_dqn_v1), trained to generalize beyond 2 humans.
# Reproduce: chronos-train --config policies/ca_dqn.yaml --out policies/ca_dqn.pt
# Differences from the paper's training: groups of 2-7 humans on ring or complete graphs,
# per-edge gain log-uniform in [0.12, 2.0] rad/s (covers the literature groups' 0.18, 0.63, 1.6),
# natural-frequency ranges up to 10 rad/s, per-step jitter and slow drift of omega_i, half of the
# episodes observed through Algorithm 1 (estimated phases), 20 s episodes, 32 envs in a batch,
# decaying epsilon, Double DQN with a hard target copy every 1000 gradient steps, batch 256.
name: ca_dqn
seed: 7
episodes: 1024
num_envs: 32
hidden: [128, 64]
learning_rate: 0.001
gamma: 0.9
buffer_size: 300000
batch_size: 256
epsilon_start: 0.5
epsilon_end: 0.02
epsilon_decay_fraction: 0.4
learning_starts: 10000
train_frequency: 1
gradient_steps: 1
target_update_interval: 1000
double_dqn: true
loss: mse
eval_seconds: 300.0
eval_jitter_std: 0.3
env:
  dt: 0.01
  episode_seconds: 20.0
  n_humans: [2, 7]
  graphs: [ring, complete]
  coupling: [0.12, 2.0]
  normalization: none
  omega_ranges: [[3.4, 4.6], [2.0, 5.0], [2.5, 7.0], [3.0, 10.0], [2.0, 4.5]]
  omega_jitter_std: [0.0, 0.4]
  omega_drift_std: [0.0, 0.1]
  theta0: [-3.141592653589793, 3.141592653589793]
  omega_a0: [-1.0, 10.0]
  omega_bounds: [-15.0, 15.0]
  reward: r_tot2
  observation: estimated
  estimated_fraction: 0.5
  position_amplitude: [0.5, 2.0]
  position_noise_std: 0.005
