"""Training: one run into a run directory (`run.train`), the episode loop (`loop`),
greedy test episodes of a finished run (`evaluate`), the progress bar, TensorBoard
logging and what `kfdqn train` says at the end (`outcome`). The run directory's layout
and checkpoints are kfdqn.rundir's; the agents are kfdqn.agents'."""
