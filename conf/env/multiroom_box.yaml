# M2: two rooms, the door is locked and its key is hidden in a box in the first room
name: multiroom_box
gym_id: InfODist-MultiRoom-Box-v0
rooms: 2
max_steps: 40
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
# batched (the default): every env of the run stepped at once by infodist.envs.batched (the
# same tasks step for step, the same layout distribution, its own layout stream; learning
# unchanged: results/batched_learning); gym: the gymnasium envs stepped one by one (the
# reference, what results up to 2026-12-18 ran, and the way in for a gym env a user brings)
backend: batched
