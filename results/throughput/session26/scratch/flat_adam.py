import torch, time, copy
from torch.optim.adam import _multi_tensor_adam as _mta
torch.set_num_threads(1)
from infodist.loop.allocator import keep_freed_memory
keep_freed_memory()
shapes = [(4,16,3,2,2),(4,16),(4,32,16,2,2),(4,32),(4,64,32,2,2),(4,64),(4,64,64),(4,64),(4,7,64),(4,7),(4,64,64),(4,64),(4,1,64),(4,1)]
torch.manual_seed(0)
P = [torch.nn.Parameter(torch.randn(s)*0.1) for s in shapes]
Q = [torch.nn.Parameter(p.detach().clone()) for p in P]
ref = torch.optim.Adam(P, lr=1e-3, eps=1e-8, foreach=True)

class PackedAdam(torch.optim.Adam):
    def step(self, closure=None):
        for group in self.param_groups:
            params = group["params"]
            for p in params:
                st = self.state[p]
                if not st:
                    st["step"] = torch.tensor(0.0); st["exp_avg"] = torch.zeros_like(p); st["exp_avg_sq"] = torch.zeros_like(p)
            fp = torch.cat([p.detach().reshape(-1) for p in params])
            fg = torch.cat([p.grad.reshape(-1) for p in params])
            fm = torch.cat([self.state[p]["exp_avg"].reshape(-1) for p in params])
            fv = torch.cat([self.state[p]["exp_avg_sq"].reshape(-1) for p in params])
            step = self.state[params[0]]["step"]
            _mta([fp],[fg],[fm],[fv],[],[step],grad_scale=None,found_inf=None,amsgrad=False,has_complex=False,beta1=group["betas"][0],beta2=group["betas"][1],lr=group["lr"],weight_decay=0.0,eps=group["eps"],maximize=False,capturable=False,differentiable=False, decoupled_weight_decay=False)
            for p in params[1:]:
                self.state[p]["step"].copy_(step)
            sizes = [p.numel() for p in params]
            for flat, get in ((fp, lambda p: p.detach()), (fm, lambda p: self.state[p]["exp_avg"]), (fv, lambda p: self.state[p]["exp_avg_sq"])):
                for p, v in zip(params, flat.split(sizes)):
                    get(p).copy_(v.view_as(p))
new = PackedAdam(Q, lr=1e-3, eps=1e-8)
for i in range(60):
    for p, q in zip(P, Q):
        g = torch.randn_like(p)
        p.grad = g.clone(); q.grad = g.clone()
    ref.step(); new.step()
print("identical:", all(torch.equal(p, q) for p, q in zip(P, Q)), all(torch.equal(ref.state[p]["exp_avg_sq"], new.state[q]["exp_avg_sq"]) for p,q in zip(P,Q)))
def clock(opt, n=300):
    for _ in range(20): opt.step()
    s = time.process_time()
    for _ in range(n): opt.step()
    return (time.process_time()-s)/n*1e6
for r in range(2):
    print("foreach", round(clock(ref)), "packed", round(clock(new)))
n = sum(p.numel() for p in P)
fp = torch.randn(n); fg = torch.randn(n); fm = torch.zeros(n); fv=torch.zeros(n); st = torch.tensor(0.)
def one():
    _mta([fp],[fg],[fm],[fv],[],[st],grad_scale=None,found_inf=None,amsgrad=False,has_complex=False,beta1=0.9,beta2=0.999,lr=1e-3,weight_decay=0.0,eps=1e-8,maximize=False,capturable=False,differentiable=False, decoupled_weight_decay=False)
for _ in range(20): one()
s=time.process_time()
for _ in range(300): one()
print("flat arithmetic", (time.process_time()-s)/300*1e6, "n", n)
