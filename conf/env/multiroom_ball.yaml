# M2: two rooms, a ball blocks the doorway of the first room
name: multiroom_ball
gym_id: InfODist-MultiRoom-Ball-v0
rooms: 2
max_steps: 40
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
