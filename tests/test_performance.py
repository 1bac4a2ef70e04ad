"""Learning within a small fixed budget (as SB3's performance tests): the algorithm must actually learn."""

from sbx_fast import SAC
from sbx_fast.common.evaluation import evaluate_policy


def test_sac_learns_pendulum(seeded_eval_env):
    # SB3 zoo's Pendulum hyperparameters (lr 1e-3); on this seed the return passes -200 after ~4k steps,
    # so 6k steps leave a wide margin against CPU-to-CPU floating point differences.
    model = SAC("MlpPolicy", "Pendulum-v1", learning_rate=1e-3, learning_starts=1000, seed=0)
    model.learn(total_timesteps=6000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"SAC did not learn Pendulum-v1: mean return {mean_reward:.1f}"
