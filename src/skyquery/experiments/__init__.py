"""The paper's experiments, each a package that runs its program through the planner."""
