# M2: two rooms, the door is locked and its key lies in the first room
name: multiroom_key
gym_id: InfODist-MultiRoom-Key-v0
rooms: 2
max_steps: 40
full_obs: false   # true -> full 13x13x3 (WxHx3) view instead of the 7x7x3 egocentric view
