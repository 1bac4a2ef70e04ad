"""The RL Zoo's jobs: hyperparameters given on the command line or in files, run folders."""
