"""hopper_bringup: the graph's YAML configuration and the `hopper` command (launch, demo, topic, node, param)."""
