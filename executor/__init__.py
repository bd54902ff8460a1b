"""executor: the tube-following MPC, its CasADi reference and the recovery harness."""
