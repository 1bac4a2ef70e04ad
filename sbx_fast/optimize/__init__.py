"""Black-box optimisation of oscillator policies (thesis 6.1.2, 6.2): CMA-ES on the host with Optuna, one
episode a trial (``optimize_host``), or a whole generation per compiled MJX call (``optimize_batched``); the
thesis's objectives (``objective``), the re-evaluation of the best candidates, the history plot (``plot``),
and the ``sbx-fast optimize`` command (``cli``).

Nothing is imported here: each module imports what it needs (Optuna, cmaes, JAX) when used.
"""
