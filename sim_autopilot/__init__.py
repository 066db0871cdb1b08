"""sim_autopilot package."""
