"""The three services of the running system: learner, executor daemon and simulated robot."""
