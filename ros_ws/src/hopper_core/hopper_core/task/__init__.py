"""The hopping task: the reward, episodes as a sequence of control ticks, and evaluation over many starts."""
