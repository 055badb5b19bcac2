# M2: three rooms with lava tiles off a shortest path
name: multiroom_n3_lava
gym_id: InfODist-MultiRoom-N3-Lava-v0
rooms: 3
max_steps: 60
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
# batched (the default): every env of the run stepped at once by infodist.envs.batched (the
# same tasks step for step, the same layout distribution, its own layout stream; learning
# unchanged: results/batched_learning); gym: the gymnasium envs stepped one by one (the
# reference, what results up to 2026-12-18 ran, and the way in for a gym env a user brings)
backend: batched
