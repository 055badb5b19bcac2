"""Method hooks: the parts of a method that act around the generic PPO loop."""
