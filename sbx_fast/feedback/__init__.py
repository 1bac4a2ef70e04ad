"""Learning gaits from human ratings (thesis 6.3): a web page shows each trial (a video of the simulated
quadruped, or the real robot in front of the operator), five buttons rate it from -2 to 2, a click ends the
trial and tells the rating to CMA-ES (Optuna's ask/tell, population 10, over the oscillators' parameters), and
the next trial starts.

- ``session``: ``FeedbackSession``, the Optuna study (in ``storage``: stop and resume a rating run) and the
  current trial;
- ``runners``: who runs a trial: ``SimulatedRunner`` (MuJoCo, rendered offscreen to MP4) or ``RobotRunner``
  (the oscillators in ``sbx_fast.deploy.control_loop``'s fixed-rate loop on a robot, until the rating);
- ``app``: the Flask application (``create_app``) and its page;
- ``rater``: ``SyntheticRater``, a stand-in for the person (a function of the trial's forward speed, with
  noise and ties), to run the experiment end to end (``bench/feedback.py``);
- ``cli``: ``sbx-fast feedback``.

Nothing is imported here: each module imports what it needs (Flask, Optuna, MuJoCo, imageio) when used.
"""
