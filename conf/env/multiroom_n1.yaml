# Sanity check (not in the curriculum): one room on the 13x13 grid, horizon 20.
name: multiroom_n1
gym_id: InfODist-MultiRoom-N1-v0
rooms: 1
max_steps: 20
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
# batched (the default): every env of the run stepped at once by infodist.envs.batched (the
# same tasks step for step, the same layout distribution, its own layout stream; learning
# unchanged: results/batched_learning); gym: the gymnasium envs stepped one by one (the
# reference, what results up to 2026-12-18 ran, and the way in for a gym env a user brings)
backend: batched
