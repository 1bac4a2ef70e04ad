"""The vendored SB3 tests that do not run against sbx_fast in the default run, each with its reason (the only list).

Keys are reasons, values are patterns of test ids relative to ``tests/sb3/`` (``fnmatch``; a pattern without
parameters matches every parametrization: ``test_run.py::test_a2c`` covers ``test_run.py::test_a2c[...]``).
Order of application (``conftest.py``): EXCLUDED (skipped, with the reason), then NEEDS_TORCH (marked ``bench``),
then SLOW (marked ``expensive``).
"""

from __future__ import annotations

# Whole files that cannot even be imported against sbx_fast (module-level use of a name sbx_fast lacks): file -> reason.
EXCLUDED_FILES: dict[str, str] = {
    "test_distributions.py": "torch internals: SB3's common.distributions are torch distributions (sbx_fast's are flax/JAX)",
}

# Skipped, with the reason.
EXCLUDED: dict[str, list[str]] = {
    "not offered yet: CnnPolicy for SAC, TD3, PPO, A2C and MultiInputPolicy with a CNN (DQN has CnnPolicy: "
    "tests/test_cnn_policy.py; these SB3 tests parametrize over the others)": [
        "test_cnn.py::*",
        "test_save_load.py::test_save_load_env_cnn",
    ],
    "declined: replay-buffer storage dtypes (_maybe_cast_dtype). uint8 images (and integer observations up to 32 bits) "
    "are stored as they are on the device and cast to float32 inside the compiled sample (256 84x84x4 frames: 46 ms "
    "uint8+cast vs 40 ms float32 on a loaded 2-core CPU, 4x less memory); but JAX has no float64 / int64 arrays "
    "without jax_enable_x64, so float64, int64 and uint64 observations are stored as float32 / int32, float16 as "
    "float32 and Discrete actions as float32 (the compute dtype of the compiled update), which this test rejects": [
        "test_buffers.py::test_buffer_dtypes"
    ],
    "declined: rollout_buffer_class / DictRolloutBuffer checks of SB3's A2C constructor (sbx_fast's rollout lives in the "
    "compiled rollout; its message differs)": ["test_buffers.py::test_custom_rollout_buffer"],
    "the HER class SB3 removed in 2.1: its vendored stand-in (tests/sb3/_sb3_support.absent) does not carry SB3's "
    "message; sbx_fast.HER's own error points to HerReplayBuffer (tests/test_sb3_paths.py)": [
        "test_her.py::test_import_error"
    ],
    "not offered: Atari (make_atari_env and the Atari wrappers need ale-py and OpenCV, not in the test extra)": [
        "test_utils.py::test_make_atari_env",
        "test_utils.py::test_vec_env_wrapper_kwargs",
        "test_utils.py::test_vec_env_monitor_kwargs",
        "test_vec_envs.py::test_video_recorder",
    ],
    "declined: pandas and matplotlib stay optional in sbx_fast (load_results returns a dict of arrays without pandas); "
    "SB3 raises ImportError at import without them": [
        "test_logger.py::test_pandas_import_error",
        "test_logger.py::test_matplotlib_import_error",
        "test_logger.py::test_sb3_import_without_optional_deps",
    ],
    "declined (safer loading, issue 25): sbx_fast never pickles code, so a lambda learning rate is saved as its "
    "current value with a warning that says to pass custom_objects={'learning_rate': ...} to load()": [
        "test_save_load.py::test_cast_lr_schedule",
    ],
    "declined: sbx_fast's get_system_info reports sbx_fast and JAX, not Stable-Baselines3 and PyTorch": [
        "test_utils.py::test_get_system_info",
    ],
    "torch internals: custom torch policies, feature extractors and optimizers (policy_kwargs with torch classes)": [
        "test_custom_policy.py::*",
        "test_train_eval_mode.py::*",
    ],
}

# Need torch itself (they build torch tensors or modules, or read torch attributes of the policy): marked ``bench``,
# run with ``-m bench`` where torch is installed.
NEEDS_TORCH: dict[str, list[str]] = {
    "needs torch (preprocess_obs on torch tensors)": ["test_preprocessing.py::test_preprocess_obs_*"],
    "needs torch (get_device, torch devices of the buffers)": ["test_buffers.py::test_device_buffer"],
    "needs torch (torch tensors logged, th.rand/th.ones as values)": [
        "test_logger.py::test_main",
        "test_logger.py::test_make_output",
        "test_logger.py::test_exclude_keys",
        "test_logger.py::test_report_video_to_tensorboard",
        "test_logger.py::test_unsupported_video_format",
        "test_logger.py::test_log_histogram",
        "test_logger.py::test_unsupported_type_histogram",
        "test_logger.py::test_report_image_to_tensorboard",
        "test_logger.py::test_unsupported_image_format",
    ],
    "needs torch (torch state dicts, th.Tensor parameters, torch policies)": [
        "test_utils.py::test_get_parameters_by_name",
        "test_utils.py::test_polyak",
        "test_sde.py::test_state_dependent_exploration_grad",
        "test_sde.py::test_sde_check",
        "test_gae.py::*",
        "test_her.py::test_save_load",
    ],
}

# Slow (they train models; about 5 s of compilation each on 2 cores): marked ``expensive``, not in the default run
# (``pytest -m expensive tests/sb3``). The default run keeps the checks of envs, wrappers, loggers and helpers.
SLOW: dict[str, list[str]] = {
    "slow, runs with -m expensive": [
        "test_callbacks.py::*",
        "test_deterministic.py::*",
        "test_dict_env.py::test_dict_spaces",
        "test_dict_env.py::test_multiprocessing",
        "test_dict_env.py::test_consistency",
        "test_dict_env.py::test_vec_normalize",
        "test_dict_env.py::test_dict_vec_framestack",
        "test_dict_env.py::test_goal_env",
        "test_identity.py::*",
        "test_n_step_replay.py::*",
        "test_predict.py::*",
        "test_run.py::*",
        "test_save_load.py::*",
        "test_sde.py::*",
        "test_spaces.py::*",
        "test_tensorboard.py::*",
        "test_her.py::test_her",
        "test_her.py::test_multiprocessing",
        "test_her.py::test_goal_selection_strategy",
        "test_her.py::test_save_load_replay_buffer",
        "test_her.py::test_full_replay_buffer",
        "test_her.py::test_performance_her",
        "test_vec_normalize.py::test_her_normalization",
        "test_callbacks.py::test_eval_success_logging",
        "test_vec_monitor.py::test_vec_monitor_ppo",
        "test_vec_normalize.py::test_offpolicy_normalization",
        "test_vec_normalize.py::test_obs_rms_vec_normalize",
        "test_logger.py::test_fps_logger",
        "test_logger.py::test_fps_no_div_zero",
        "test_logger.py::test_ep_buffers_stats_window_size",
        "test_logger.py::test_rollout_success_rate_onpolicy_algo",
        "test_logger.py::test_env",
        "test_logger.py::test_set_logger",
        "test_utils.py::test_env_auto_monitor_wrap",
        "test_buffers.py::test_env",
        "test_buffers.py::test_replay_buffer_normalization",
        "test_utils.py::test_evaluate_policy*",
        "test_utils.py::test_evaluate_vector_env",
        "test_utils.py::test_policy_is_vectorized_obs",
        "test_vec_envs.py::test_vecenv_wrapper_getattr",
        "test_vec_envs.py::test_subproc_start_method",
        "test_vec_envs.py::test_*[[]*SubprocVecEnv*",  # each starts worker processes (the DummyVecEnv twins stay)
        "test_vec_envs.py::test_vec_seeding[[]SubprocVecEnv*",
        "test_vec_envs.py::test_vec_deterministic[[]SubprocVecEnv*",
    ],
}
