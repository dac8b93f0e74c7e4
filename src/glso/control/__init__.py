"""Control: the MPPI trajectory optimiser, the task objective and design evaluation."""
