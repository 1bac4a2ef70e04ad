# The search spaces of `sbx-fast tune`: rl-zoo3 2.9.2's samplers (rl_zoo3/hyperparams_opt.py, MIT licence,
# Copyright (c) 2019 Antonin Raffin) written as data. `--search-space FILE` overrides an algorithm's entry with
# the same layout. A parameter is one of
#   {type: float, low: L, high: H, log: true|false}
#   {type: int, low: L, high: H, log: ...}       high may be {param: NAME, offset: K, at_most: M}:
#                                                min(value of NAME + K, M), a parameter sampled before it
#   {type: categorical, choices: [...]}
# and the sampled values become hyperparameters as rl-zoo3's converters do (zoo/search_space.py): one_minus_X ->
# X = 1 - value, X_pow -> X = 2 ** value, net_arch names -> layer sizes, activation_fn names -> activations,
# train_freq -> gradient_steps (divided by subsample_steps for DQN), n_quantiles -> policy_kwargs.
# CrossQ and DroQ have no sampler in rl-zoo3: they use SAC's space.

sac: &sac
  one_minus_gamma: {type: float, low: 0.0001, high: 0.03, log: true}
  batch_size_pow: {type: int, low: 2, high: 11}
  learning_rate: {type: float, low: 1.0e-5, high: 0.002, log: true}
  train_freq: {type: int, low: 1, high: 10}
  tau: {type: float, low: 0.001, high: 0.08, log: true}
  net_arch: {type: categorical, choices: [small, medium, big]}

crossq: *sac
droq: *sac

tqc:
  <<: *sac
  n_quantiles: {type: int, low: 5, high: 50}
  top_quantiles_to_drop_per_net: {type: int, low: 0, high: {param: n_quantiles, offset: -1, at_most: 5}}

td3: &td3
  one_minus_gamma: {type: float, low: 0.0001, high: 0.03, log: true}
  batch_size_pow: {type: int, low: 2, high: 11}
  learning_rate: {type: float, low: 1.0e-5, high: 0.002, log: true}
  train_freq: {type: int, low: 1, high: 10}
  tau: {type: float, low: 0.001, high: 0.08, log: true}
  noise_type: {type: categorical, choices: [ornstein-uhlenbeck, normal, null]}
  noise_std: {type: float, low: 0.0, high: 0.5}
  net_arch: {type: categorical, choices: [small, medium, big]}

ddpg: *td3

dqn:
  one_minus_gamma: {type: float, low: 0.0001, high: 0.03, log: true}
  batch_size_pow: {type: int, low: 2, high: 11}
  learning_rate: {type: float, low: 1.0e-5, high: 0.002, log: true}
  train_freq: {type: int, low: 1, high: 10}
  subsample_steps: {type: int, low: 1, high: {param: train_freq, offset: 0, at_most: 8}}
  exploration_final_eps: {type: float, low: 0.0, high: 0.2}
  exploration_fraction: {type: float, low: 0.0, high: 0.5}
  target_update_interval: {type: int, low: 1, high: 20000, log: true}
  net_arch: {type: categorical, choices: [small, medium, big]}

ppo:
  batch_size_pow: {type: int, low: 2, high: 10}
  n_steps_pow: {type: int, low: 5, high: 12}
  one_minus_gamma: {type: float, low: 0.0001, high: 0.03, log: true}
  one_minus_gae_lambda: {type: float, low: 0.0001, high: 0.1, log: true}
  learning_rate: {type: float, low: 1.0e-5, high: 0.002, log: true}
  ent_coef: {type: float, low: 1.0e-8, high: 0.1, log: true}
  clip_range: {type: categorical, choices: [0.1, 0.2, 0.3, 0.4]}
  n_epochs: {type: categorical, choices: [1, 5, 10, 20]}
  max_grad_norm: {type: float, low: 0.3, high: 2.0}
  net_arch: {type: categorical, choices: [tiny, small, medium]}
  activation_fn: {type: categorical, choices: [tanh, relu]}

a2c:
  n_steps: {type: categorical, choices: [32, 64, 128, 256, 512, 1024, 2048]}
  one_minus_gamma: {type: float, low: 0.0001, high: 0.03, log: true}
  one_minus_gae_lambda: {type: float, low: 0.0001, high: 0.1, log: true}
  learning_rate: {type: float, low: 1.0e-5, high: 0.002, log: true}
  max_grad_norm: {type: float, low: 0.3, high: 2.0}
  ent_coef: {type: float, low: 1.0e-8, high: 0.1, log: true}
  net_arch: {type: categorical, choices: [small, medium]}
  activation_fn: {type: categorical, choices: [tanh, relu]}
