import torch
from infodist.loop.allocator import keep_freed_memory
from scripts.time_update import population_and_batch
keep_freed_memory()
pop, b = population_and_batch(4)
for _ in range(2): pop.update(b)

import time, statistics
from infodist.loop.population import RunFrames, minibatch_frames
stacked = torch.stack(list(b)); stacked.names=[None,None,"time"]
with torch.no_grad(): pop.gae(stacked)
flat = minibatch_frames(stacked.reshape(4,-1), pop.loss_module); take = RunFrames(flat)
rows = torch.stack([torch.randperm(2048)[:256] for _ in range(4)])
mb = take(rows)
nets = pop.loss_module._networks
obs = mb.get(nets.obs_key)
def clock(fn, n=100):
    for _ in range(10): fn()
    s=time.process_time()
    for _ in range(n): fn()
    return (time.process_time()-s)/n*1e3
emb = nets.encoder(obs)
print("encoder fwd", clock(lambda: nets.encoder(obs)))
print("encoder fwd+bwd", clock(lambda: nets.encoder(obs).sum().backward()))
e2 = emb.detach().requires_grad_()
print("actor head fwd", clock(lambda: nets.actor_head(e2)))
print("critic feats+value fwd", clock(lambda: nets.critic_value(nets.critic_features(e2))))
print("heads fwd+bwd", clock(lambda: (nets.actor_head(e2).sum()+nets.critic_value(nets.critic_features(e2)).sum()).backward()))
print("loss fwd", clock(lambda: pop.loss_module(mb)))
def full():
    l = pop.loss_module(mb)
    (l["loss_objective"].sum()+l["loss_critic"].sum()+l["loss_entropy"].sum()).backward()
print("loss fwd+bwd", clock(full))
