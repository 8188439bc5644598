"""The supervisor process: owns S, re-plans it when robots come and go, answers the control
queries and records the run (supervisor, replan, recorder)."""
