"""The learners: the paper's actor-critic and the CMA-ES comparator, over the same policy."""
