"""Random model parameters + schedules. lambda depends only on the model/schedule (information
matrices are data independent); seeds change parameters, schedule and data (means)."""
import numpy as np, sys
from gi import Model
from schemes import run, central
from lag import run_lag
N=int(sys.argv[1]); K=60
def lu(rng,a,b): return float(np.exp(rng.uniform(np.log(a),np.log(b))))
out={}
for common in ['cv','rw']:
  for local in ['bias','pose']:
    for sched in ['g1','g2','g5','g20','mixed']:
      acc={}
      for s in range(N):
        rng=np.random.default_rng(1000+s)
        par=dict(q=lu(rng,0.01,1),R=lu(rng,0.1,2),Pl0=lu(rng,0.5,10),Ql=lu(rng,0.005,0.5),Rabs=lu(rng,0.05,1),abs_every=int(rng.integers(2,9)))
        M=Model(common,local,rng,K=K,par=par); ex=central(M)
        if sched=='mixed':
            ex_t=[];t=0
            while True:
                t+=int(rng.choice([1,2,5,20]))
                if t>K: break
                ex_t.append(t)
        else:
            g=int(sched[1:]); ex_t=list(range(g,K+1,g))
        E=set(ex_t); first=ex_t[0]
        for name,f in [('window L=0',lambda: run_lag(M,E,0,ex)),('origin L=inf',lambda: run_lag(M,E,None,ex)),
                       ('cur-step CF',lambda: run(M,E,'cur',ex)),('replay',lambda: run(M,E,'replay',ex))]:
            res=f()
            for x in res:
                key=(name,'first' if x[0]==first else 'later')
                a=acc.setdefault(key,[-np.inf,np.inf,0.0])
                a[0]=max(a[0],x[2]);a[1]=min(a[1],x[3]);a[2]=max(a[2],x[4])
      for (name,ph),a in sorted(acc.items()):
          print(f'{common} {local:4s} {sched:5s} {name:12s} {ph:5s} lmax {a[0]:.9f} lmin {a[1]:.9f} max|dmean| {a[2]:.1e}',flush=True)
