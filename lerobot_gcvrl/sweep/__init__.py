"""Fig. 3 as a sweep: the grid of cells, submitit jobs (local processes or SLURM), gathering results."""
