"""Learning within a small fixed budget (as SB3's performance tests): the algorithm must actually learn."""

from sbx_fast import SAC
from sbx_fast.common.evaluation import evaluate_policy


def test_sac_learns_pendulum(seeded_eval_env):
    # SB3 zoo's Pendulum learning rate (1e-3) with a [64, 64] net so that the test stays short on a CPU: on this seed
    # the seeded evaluation gives about -175 after 4k steps.
    model = SAC(
        "MlpPolicy", "Pendulum-v1", learning_rate=1e-3, learning_starts=500, policy_kwargs=dict(net_arch=[64, 64]), seed=0
    )
    model.learn(total_timesteps=4000)
    mean_reward, _ = evaluate_policy(model, seeded_eval_env("Pendulum-v1"), n_eval_episodes=10, deterministic=True)
    assert mean_reward > -300, f"SAC did not learn Pendulum-v1: mean return {mean_reward:.1f}"
