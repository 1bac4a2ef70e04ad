# droq's hyperparameters in the RL Zoo's format (sbx-fast train --algo droq --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# sbx_fast's own (rl-zoo3 has no DroQ file): SAC's rl-zoo3 entries with DroQ's defaults (gradient_steps 20,
# policy_delay 20, dropout_rate 0.01, layer_norm), so SAC's train_freq/gradient_steps/gSDE settings are left out.

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

MountainCarContinuous-v0:
  n_timesteps: 50000.0
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0

Pendulum-v1:
  n_timesteps: 10000
  policy: MlpPolicy
  learning_rate: 0.001

LunarLanderContinuous-v3:
  n_timesteps: 500000.0
  policy: MlpPolicy
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: auto
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  policy_kwargs: dict(net_arch=[400, 300])

BipedalWalker-v3:
  n_timesteps: 500000.0
  policy: MlpPolicy
  learning_rate: 0.00073
  buffer_size: 300000
  batch_size: 256
  ent_coef: auto
  gamma: 0.98
  tau: 0.02
  learning_starts: 10000

BipedalWalkerHardcore-v3:
  n_timesteps: 10000000.0
  policy: MlpPolicy
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 0.005
  gamma: 0.99
  tau: 0.01
  learning_starts: 10000
  policy_kwargs: dict(net_arch=[400, 300])

HalfCheetah-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Ant-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Hopper-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Walker2d-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Humanoid-v5:
  n_timesteps: 2000000.0
  policy: MlpPolicy
  learning_starts: 10000

Swimmer-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  gamma: 0.999

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
