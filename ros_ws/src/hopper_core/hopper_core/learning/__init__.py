"""Learning the gain schedule: RBF Q-function, batch (the report's) and online SARSA / Q-learning, and the
CMA-ES tuner of the best fixed gains. numpy and scikit-learn only (cma for the tuner, imported when used)."""
