"""InfODist (paper section 3.2), in one place.

- ``hook``: :class:`InfODistHook`, which owns the ensemble, its data and its online updates
  (built from ``conf/method/infodist.yaml`` through :class:`InfODistSettings`);
- ``settings``: the typed settings and their checks;
- ``ensemble``: the goal-proximity ensemble, its targets and losses;
- ``demonstrations``, ``episodes``, ``buffers``, ``experience_graph``: its data and labels;
- the reward itself is a pair of TorchRL transforms, ``infodist.transforms.informative_reward``
  (``ProximityReward``, ``UncertaintyPenalty``).
"""
