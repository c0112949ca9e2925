import numpy as np, sys
from gi import Model
from lag import run_lag, coupling
from schemes import central
seeds=range(int(sys.argv[1]))
for common in ['cv','rw']:
  for local in ['bias','pose']:
    Ms=[Model(common,local,np.random.default_rng(100+s),K=40) for s in seeds]
    exs=[central(M) for M in Ms]
    print(common,local,'coupling |l0-l1 | c_t0| at t0=1,2,5,20:',' '.join('%.3f'%np.max([coupling(M,t0) for M in Ms]) for t0 in [1,2,5,20]))
    for g in [1,2,5,20]:
      for L in [0,1,2,5,10,None]:
        A=[];F=[]
        for M,ex in zip(Ms,exs):
            res=run_lag(M,set(range(g,M.K+1,g)),L,ex)
            A+= [x[2:] for x in res]; F+=[x[2:] for x in res if x[0]==g]
        A=np.array(A);F=np.array(F)
        print(f'  g={g:2d} L={str(L):4s} first gap: lmax-1 {F[:,0].max()-1:+.1e} lmin-1 {F[:,1].min()-1:+.1e} dm {F[:,2].max():.1e} | all gaps: lmax {A[:,0].max():.6f} lmin {A[:,1].min():.6f} dm {A[:,2].max():.1e} cons {A[:,3].max():.0e}')
