"""Message sizes and numerical rank of the window increment (msg - common window prior)."""
import numpy as np
from gi import Model
from schemes import Robot, traj_prior
from lag import ext
print('dense window message floats = N(N+1)/2 + N, N = n(g+1)')
for n in [1,2,4,6]:
    print(' n=%d: '%n + ' '.join('g=%d:%d'%(g, n*(g+1)*(n*(g+1)+1)//2 + n*(g+1)) for g in [1,2,5,10,20,50]))
for common,local in [('cv','bias'),('cv','pose'),('rw','bias'),('rw','pose')]:
    M=Model(common,local,np.random.default_rng(5),K=30)
    # first gap 0..g from the prior, and a gap after a sync at t0=10 (full-trajectory common part)
    for t0,g in [(0,5),(0,20),(10,5),(10,20)]:
        R=Robot(M,1)
        for t in range(t0+g+1): R.step(t,keep=True)
        if t0==0:
            wk=[('c',s) for s in range(0,g+1)]; Cw=ext(M,[('c',0)],np.linalg.inv(M.P0),np.zeros(M.n),wk)
        else:  # common = robot's own marginal on c_0..t0 given data to t0 (stands in for a synced C)
            R0=Robot(M,1)
            for t in range(t0+1): R0.step(t,keep=True)
            ck=[('c',s) for s in range(0,t0+1)]; Yc,yc=R0.cmarg(ck)
            wk=[('c',s) for s in range(0,t0+g+1)]; Cw=ext(M,ck,Yc,yc,wk)
        Ym,ym=R.cmarg(wk); D=Ym-Cw[0]
        sv=np.linalg.svd(D,compute_uv=False); rk=int((sv>1e-9*sv[0]).sum())
        nz=sum(1 for s in range(len(wk)) if np.abs(D[s*M.n:(s+1)*M.n]).max()>1e-9*np.abs(D).max())
        print(f'{common} {local} t0={t0} g={g}: window dim {len(wk)*M.n}, increment rank {rk} (new scalar meas {M.m*g + (1 if t0==0 else 0)*M.m}), block-rows touched {nz}/{len(wk)}')
