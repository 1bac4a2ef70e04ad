"""SB3's ``common.results_plotter``, which sbx_fast does not offer.

Importing this module works; each of SB3's names raises an error that says what to use instead.
"""

from sbx_fast.common._compat import missing_names

_PLOTTING = (
    "sbx_fast has no plotting helpers; sbx_fast.common.monitor.load_results(folder) reads the Monitor files "
    "(a pandas DataFrame with columns r, l, t when pandas is installed) for any plotting library"
)
_NAMES = (
    "X_TIMESTEPS",
    "X_EPISODES",
    "X_WALLTIME",
    "POSSIBLE_X_AXES",
    "EPISODES_WINDOW",
    "rolling_window",
    "window_func",
    "ts2xy",
    "plot_curves",
    "plot_results",
)

__getattr__ = missing_names(__name__, dict.fromkeys(_NAMES, _PLOTTING))
