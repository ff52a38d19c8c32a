"""Tools built on the planner: closed-loop simulation, benchmarks, the fuzz campaign, the paper's
reproduction."""
