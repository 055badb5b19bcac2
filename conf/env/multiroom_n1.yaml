# Sanity check (not in the curriculum): one room on the 13x13 grid, horizon 20.
name: multiroom_n1
gym_id: InfODist-MultiRoom-N1-v0
rooms: 1
max_steps: 20
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
