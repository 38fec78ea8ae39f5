"""q_scheduler_node: chooses and publishes controller gains at every bound of the hopper."""
