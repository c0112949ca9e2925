"""One-sided loss: robot0 -> robot1 delivered every step in a window, robot1 -> robot0 lost; then both
directions at a sync step. Channel for 1->0 = robot0's own last window message that robot1 had fused
(acknowledged), extended through the common dynamics."""
import numpy as np, sys
from gi import Model
from schemes import central
from lag import run_lag
N=int(sys.argv[1]); K=40
def lu(rng,a,b): return float(np.exp(rng.uniform(np.log(a),np.log(b))))
scen={'A: oneway 1..4, sync 5, then every 5':(set(range(5,K+1,5)),set(range(1,5))),
      'A20: oneway 1..19, sync 20,30,40':({20,30,40},set(range(1,20))),
      'B: sync 5, oneway 6..14, sync 15, sync 20, oneway 21..29, sync 30,35,40':({5,15,20,30,35,40},set(range(6,15))|set(range(21,30)))}
for common in ['cv','rw']:
  for local in ['bias','pose']:
    for sn,(sync,ow) in scen.items():
      for L,naive in [(None,False),(None,True),(0,False)]:
        acc={}
        for s in range(N):
            rng=np.random.default_rng(2000+s)
            par=dict(q=lu(rng,0.01,1),R=lu(rng,0.1,2),Pl0=lu(rng,0.5,10),Ql=lu(rng,0.005,0.5),Rabs=lu(rng,0.05,1),abs_every=int(rng.integers(2,9)))
            M=Model(common,local,rng,K=K,par=par); ex=central(M)
            res=run_lag(M,sync,L,ex,oneway=ow,naive=naive)
            firstsync=min(t for t in sync if t>max(t for t in ow if t<min(sync|{99})) ) if min(ow)<min(sync) else min(sync)
            for x in res:
                ph = 'oneway' if x[1]=='oneway-recv1' else ('sync after 1st oneway' if x[0]==min(t for t in sync if t>min(ow)) else 'other syncs')
                a=acc.setdefault(ph,[-np.inf,np.inf,0.0]); a[0]=max(a[0],x[2]);a[1]=min(a[1],x[3]);a[2]=max(a[2],x[4])
        tag='full-traj(L=inf)' if L is None else 'window L=0'
        if naive: tag+=' NAIVE channel=C'
        for ph,a in acc.items():
            print(f'{common} {local:4s} [{sn}] {tag:30s} {ph:22s} lmax {a[0]:.9f} lmin {a[1]:.9f} max|dmean| {a[2]:.1e}',flush=True)
