"""Train SAC on Pendulum-v1, keep the best model, reload it and evaluate it.

The same script runs with ``from stable_baselines3 import SAC`` (and its callbacks and
evaluate_policy) in place of the sbx_fast imports; only the speed changes.
"""

import gymnasium as gym

from sbx_fast import SAC
from sbx_fast.common.callbacks import CheckpointCallback, EvalCallback
from sbx_fast.common.evaluation import evaluate_policy
from sbx_fast.common.monitor import Monitor

model = SAC("MlpPolicy", "Pendulum-v1", learning_rate=1e-3, verbose=1, seed=0, tensorboard_log="runs/")
model.learn(
    total_timesteps=20_000,
    progress_bar=True,
    callback=[
        EvalCallback(Monitor(gym.make("Pendulum-v1")), eval_freq=2000, best_model_save_path="best/", log_path="best/"),
        CheckpointCallback(save_freq=5000, save_path="ckpt/"),
    ],
)
model.save("sac_pendulum")

model = SAC.load("sac_pendulum")
env = Monitor(gym.make("Pendulum-v1"))  # Monitor: evaluate_policy reports the true episode returns
obs, _ = env.reset(seed=0)
action, _ = model.predict(obs, deterministic=True)
mean, std = evaluate_policy(model, env, n_eval_episodes=10)
print(f"mean return {mean:.1f} ± {std:.1f}")
