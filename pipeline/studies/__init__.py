"""Studies beyond the paper's tables: the configuration-space map, the synthetic task, sample size, the study
across robots, and their statistics."""
