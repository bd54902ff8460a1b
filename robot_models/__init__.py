"""robot_models: the 36-joint ATHLETE in Pinocchio and robots of example-robot-data."""
