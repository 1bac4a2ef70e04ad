# a2c's hyperparameters in the RL Zoo's format (sbx-fast train --algo a2c --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/a2c.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

CartPole-v1:
  n_envs: 8
  n_timesteps: 500000.0
  policy: MlpPolicy
  ent_coef: 0.0

LunarLander-v3:
  n_envs: 8
  n_timesteps: 200000.0
  policy: MlpPolicy
  gamma: 0.995
  n_steps: 5
  learning_rate: lin_0.00083
  ent_coef: 1.0e-05

MountainCar-v0:
  normalize: true
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  ent_coef: 0.0

Acrobot-v1:
  normalize: true
  n_envs: 16
  n_timesteps: 500000.0
  policy: MlpPolicy
  ent_coef: 0.0

Pendulum-v1:
  normalize: true
  n_envs: 8
  n_timesteps: 1000000.0
  policy: MlpPolicy
  ent_coef: 0.0
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.9
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_7e-4
  use_sde: true
  policy_kwargs: dict(log_std_init=-2, ortho_init=False)

LunarLanderContinuous-v3:
  normalize: true
  n_envs: 4
  n_timesteps: 5000000.0
  policy: MlpPolicy
  ent_coef: 0.0
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.99
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_7e-4
  use_sde: true
  policy_kwargs: dict(log_std_init=-2, ortho_init=False)

MountainCarContinuous-v0:
  normalize: true
  n_envs: 4
  n_steps: 100
  n_timesteps: 100000.0
  policy: MlpPolicy
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 16
  policy_kwargs: dict(log_std_init=0.0, ortho_init=False)

BipedalWalker-v3:
  normalize: true
  n_envs: 16
  n_timesteps: 5000000.0
  policy: MlpPolicy
  ent_coef: 0.0
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.99
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_0.00096
  use_sde: true
  policy_kwargs: dict(log_std_init=-2, ortho_init=False)

BipedalWalkerHardcore-v3:
  normalize: true
  n_envs: 32
  n_timesteps: 200000000.0
  policy: MlpPolicy
  ent_coef: 0.001
  max_grad_norm: 0.5
  n_steps: 8
  gae_lambda: 0.9
  vf_coef: 0.4
  gamma: 0.99
  use_rms_prop: true
  normalize_advantage: false
  learning_rate: lin_0.0008
  use_sde: true
  policy_kwargs: dict(log_std_init=-2, ortho_init=False)

HalfCheetah-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy

Ant-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy

Hopper-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy

Walker2d-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy

Humanoid-v5:
  normalize: true
  n_timesteps: 2000000.0
  policy: MlpPolicy

Swimmer-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy
  gamma: 0.9999

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  gamma: 0.995

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  gamma: 0.995

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  gamma: 0.95
