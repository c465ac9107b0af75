"""The paper's equations: DMPs, gain schedules, the PD law, Table 1; no robot, no physics."""
