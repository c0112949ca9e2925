import numpy as np, sys
SC=sys.argv[1].split(',')
from gi import Model
from schemes import run, central
for common in ['cv','rw']:
  for local in ['bias','pose']:
    M=Model(common,local,np.random.default_rng(1),K=40)
    ex=central(M)
    for g in [1,2,5,20]:
        exch=set(range(g,M.K+1,g))
        for sc in SC:
            res=run(M,exch,sc,ex)
            a=np.array([x[2:] for x in res])
            first=[x for x in res if x[0]==g]
            f=np.array([x[2:] for x in first])
            print(common,local,'g=%2d'%g,sc.ljust(7),'first: lmax %.9f lmin %.9f dm %.1e | all: lmax %.9f lmin %.9f dm %.1e cons %.1e'%(f[:,0].max(),f[:,1].min(),f[:,2].max(),a[:,0].max(),a[:,1].min(),a[:,2].max(),a[:,3].max()))
