"""First gap only, random params: per-seed worst direction (max over both robots); report range over seeds."""
import numpy as np, sys
from gi import Model
from schemes import run, central
from lag import run_lag
N=int(sys.argv[1])
def lu(rng,a,b): return float(np.exp(rng.uniform(np.log(a),np.log(b))))
for common in ['cv','rw']:
  for local in ['bias','pose']:
    for g in [1,2,5,20]:
      r={'win':[], 'cur':[], 'rep':[]}
      for s in range(N):
        rng=np.random.default_rng(1000+s)
        par=dict(q=lu(rng,0.01,1),R=lu(rng,0.1,2),Pl0=lu(rng,0.5,10),Ql=lu(rng,0.005,0.5),Rabs=lu(rng,0.05,1),abs_every=int(rng.integers(2,9)))
        M=Model(common,local,rng,K=g,par=par); ex=central(M)
        w=run_lag(M,{g},0,ex); r['win'].append(max(max(abs(x[2]-1),abs(x[3]-1)) for x in w))
        r['cur'].append(max(x[2] for x in run(M,{g},'cur',ex)))
        r['rep'].append(max(x[2] for x in run(M,{g},'replay',ex)))
      print(f"{common} {local:4s} g={g:2d}: window max|lam-1| {max(r['win']):.1e} | cur-step CF lmax range [{min(r['cur']):.4f}, {max(r['cur']):.4f}] | replay lmax range [{min(r['rep']):.4f}, {max(r['rep']):.4f}]",flush=True)
