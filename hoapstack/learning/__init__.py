"""Learning the CoM policy: features, Gaussian policy, actor-critic, CMA-ES, task, export."""
