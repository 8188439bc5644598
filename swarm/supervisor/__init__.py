"""The supervisor process: owns S, re-plans it when robots come and go, answers the control
queries and records the run; a class per role (authority, guard, presence, intake, truth,
planning, control), composed by supervisor.py, and the pure re-plans (replan) and the
recorder."""
