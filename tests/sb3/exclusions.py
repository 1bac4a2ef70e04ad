"""The vendored SB3 tests that do not run against sbx_fast in the default run, each with its reason (the only list).

Keys are reasons, values are patterns of test ids relative to ``tests/sb3/`` (``fnmatch``; a pattern without
parameters matches every parametrization: ``test_run.py::test_a2c`` covers ``test_run.py::test_a2c[...]``).
"""

from __future__ import annotations

# Whole files that cannot even be imported against sbx_fast (module-level use of a name sbx_fast lacks): file -> reason.
EXCLUDED_FILES: dict[str, str] = {
    "test_distributions.py": "torch distributions (SB3's common.distributions are torch modules; sbx_fast's are flax)",
    "test_identity.py": "needs SB3's IdentityEnv test envs (not in sbx_fast yet)",
}

# Skipped, with the reason.
EXCLUDED: dict[str, list[str]] = {}

# Need torch itself (they build torch tensors or modules): marked ``bench``, run with ``-m bench`` where torch is installed.
NEEDS_TORCH: dict[str, list[str]] = {}

# Slow: marked ``expensive`` (not in the default run; ``pytest -m expensive tests/sb3``).
SLOW: dict[str, list[str]] = {}
