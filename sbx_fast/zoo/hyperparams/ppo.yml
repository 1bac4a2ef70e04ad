# ppo's hyperparameters in the RL Zoo's format (sbx-fast train --algo ppo --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/ppo.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

Pendulum-v1:
  n_envs: 4
  n_timesteps: 100000.0
  policy: MlpPolicy
  n_steps: 1024
  gae_lambda: 0.95
  gamma: 0.9
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 0.001
  clip_range: 0.2
  use_sde: true
  sde_sample_freq: 4

CartPole-v1:
  n_envs: 8
  n_timesteps: 100000.0
  policy: MlpPolicy
  n_steps: 32
  batch_size: 256
  gae_lambda: 0.8
  gamma: 0.98
  n_epochs: 20
  ent_coef: 0.0
  learning_rate: lin_0.001
  clip_range: lin_0.2

MountainCar-v0:
  normalize: true
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  n_steps: 16
  gae_lambda: 0.98
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.0

MountainCarContinuous-v0:
  normalize: true
  n_envs: 1
  n_timesteps: 20000.0
  policy: MlpPolicy
  batch_size: 256
  n_steps: 8
  gamma: 0.9999
  learning_rate: 7.77e-05
  ent_coef: 0.00429
  clip_range: 0.1
  n_epochs: 10
  gae_lambda: 0.9
  max_grad_norm: 5
  vf_coef: 0.19
  use_sde: true
  policy_kwargs: dict(log_std_init=-3.29, ortho_init=False)

Acrobot-v1:
  normalize: true
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  n_steps: 256
  gae_lambda: 0.94
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.0

BipedalWalker-v3:
  normalize: true
  n_envs: 32
  n_timesteps: 5000000.0
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 64
  gae_lambda: 0.95
  gamma: 0.999
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: 0.0003
  clip_range: 0.18

BipedalWalkerHardcore-v3:
  normalize: true
  n_envs: 16
  n_timesteps: 100000000.0
  policy: MlpPolicy
  n_steps: 2048
  batch_size: 64
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.001
  learning_rate: lin_2.5e-4
  clip_range: lin_0.2

LunarLander-v3:
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 64
  gae_lambda: 0.98
  gamma: 0.999
  n_epochs: 4
  ent_coef: 0.01

LunarLanderContinuous-v3:
  n_envs: 16
  n_timesteps: 1000000.0
  policy: MlpPolicy
  n_steps: 1024
  batch_size: 64
  gae_lambda: 0.98
  gamma: 0.999
  n_epochs: 4
  ent_coef: 0.01

Ant-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy

Swimmer-v5:
  normalize: true
  n_timesteps: 1000000.0
  policy: MlpPolicy
  gamma: 0.9999
  n_envs: 4
  n_steps: 1024
  batch_size: 256
  learning_rate: 0.0006
  gae_lambda: 0.98

HalfCheetah-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 64
  n_steps: 512
  gamma: 0.98
  learning_rate: 2.0633e-05
  ent_coef: 0.000401762
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.92
  max_grad_norm: 0.8
  vf_coef: 0.58096
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

Hopper-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 32
  n_steps: 512
  gamma: 0.999
  learning_rate: 9.80828e-05
  ent_coef: 0.00229519
  clip_range: 0.2
  n_epochs: 5
  gae_lambda: 0.99
  max_grad_norm: 0.7
  vf_coef: 0.835671
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

HumanoidStandup-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 10000000.0
  batch_size: 32
  n_steps: 512
  gamma: 0.99
  learning_rate: 2.55673e-05
  ent_coef: 3.62109e-06
  clip_range: 0.3
  n_epochs: 20
  gae_lambda: 0.9
  max_grad_norm: 0.7
  vf_coef: 0.430793
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

Humanoid-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 10000000.0
  batch_size: 256
  n_steps: 512
  gamma: 0.95
  learning_rate: 3.56987e-05
  ent_coef: 0.00238306
  clip_range: 0.3
  n_epochs: 5
  gae_lambda: 0.9
  max_grad_norm: 2
  vf_coef: 0.431892
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

InvertedDoublePendulum-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 512
  n_steps: 128
  gamma: 0.98
  learning_rate: 0.000155454
  ent_coef: 1.05057e-06
  clip_range: 0.4
  n_epochs: 10
  gae_lambda: 0.8
  max_grad_norm: 0.5
  vf_coef: 0.695929

InvertedPendulum-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 64
  n_steps: 32
  gamma: 0.999
  learning_rate: 0.000222425
  ent_coef: 1.37976e-07
  clip_range: 0.4
  n_epochs: 5
  gae_lambda: 0.9
  max_grad_norm: 0.3
  vf_coef: 0.19816

Reacher-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 32
  n_steps: 512
  gamma: 0.9
  learning_rate: 0.000104019
  ent_coef: 7.52585e-08
  clip_range: 0.3
  n_epochs: 5
  gae_lambda: 1.0
  max_grad_norm: 0.9
  vf_coef: 0.950368

Walker2d-v5:
  normalize: true
  n_envs: 1
  policy: MlpPolicy
  n_timesteps: 1000000.0
  batch_size: 32
  n_steps: 512
  gamma: 0.99
  learning_rate: 5.05041e-05
  ent_coef: 0.000585045
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.95
  max_grad_norm: 1
  vf_coef: 0.871923

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  n_envs: 1
  batch_size: 64
  n_steps: 512
  gamma: 0.995
  learning_rate: 2.0633e-05
  ent_coef: 0.000401762
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.92
  max_grad_norm: 0.8
  vf_coef: 0.58096
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  n_envs: 1
  batch_size: 64
  n_steps: 512
  gamma: 0.995
  learning_rate: 2.0633e-05
  ent_coef: 0.000401762
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.92
  max_grad_norm: 0.8
  vf_coef: 0.58096
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: true
  n_envs: 1
  batch_size: 64
  n_steps: 512
  gamma: 0.95
  learning_rate: 2.0633e-05
  ent_coef: 0.000401762
  clip_range: 0.1
  n_epochs: 20
  gae_lambda: 0.92
  max_grad_norm: 0.8
  vf_coef: 0.58096
  policy_kwargs: dict( log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[256, 256], vf=[256, 256])
    )
