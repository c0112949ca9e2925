"""Optional: 3 robots on a chain A - B - K. A holds (c1, bA), B holds (c1, c2, bB), K holds (c2, bK).
zA = H c1 + bA (+ abs bA every 5), zB1 = H c1 + bB, zB2 = H c2 + bB (bB links c1 and c2), zK = H c2 + bK.
Per-link trajectory channel rule. At each sync step: (1) A<->B exchange c1-window marginals,
(2) B<->K exchange c2-window marginals (B's includes A's info), (3) B->A again (carries K's info);
link channels are the identical post-exchange marginals. L=None keeps full trajectories, L=0 = window rule."""
import numpy as np, sys
from gi import Info, compare
import scipy.linalg as sla

def model(common, rng, K):
    if common == 'cv':
        I2=np.eye(2); F=np.block([[I2,I2],[0*I2,I2]]); q=0.1
        Q=q*np.block([[I2/3,I2/2],[I2/2,I2]]); H=np.hstack([I2,0*I2]); P0=np.diag([10.,10,1,1]); n,m=4,2
    else:
        F=np.eye(1);Q=0.1*np.eye(1);H=np.eye(1);P0=10*np.eye(1);n,m=1,1
    R=0.5*np.eye(m); Pb=4*np.eye(m); Rabs=0.3*np.eye(m)
    c={1:rng.multivariate_normal(np.zeros(n),P0),2:rng.multivariate_normal(np.zeros(n),P0)}
    b={r:rng.multivariate_normal(np.zeros(m),Pb) for r in 'ABK'}
    Z=[]
    for t in range(K+1):
        if t>0:
            for a in (1,2): c[a]=F@c[a]+rng.multivariate_normal(np.zeros(n),Q)
        nz=lambda: rng.multivariate_normal(np.zeros(m),R)
        zt=[('A',1,H@c[1]+b['A']+nz()),('B',1,H@c[1]+b['B']+nz()),('B',2,H@c[2]+b['B']+nz()),('K',2,H@c[2]+b['K']+nz())]
        ab=b['A']+rng.multivariate_normal(np.zeros(m),Rabs) if t%5==0 and t>0 else None
        Z.append((zt,ab))
    return dict(F=F,Q=Q,H=H,P0=P0,n=n,m=m,R=R,Pb=Pb,Rabs=Rabs,Z=Z,K=K)

def dyn(g,M,k0,k1):
    A=np.hstack([-M['F'],np.eye(M['n'])]); g.add([k0,k1],A.T@np.linalg.inv(M['Q'])@A)

def meas(g,M,t,who):
    zt,ab=M['Z'][t]; Ri=np.linalg.inv(M['R'])
    for r,a,z in zt:
        if r in who:
            A=np.hstack([M['H'],np.eye(M['m'])]); g.add([(a,t),('b',r)],A.T@Ri@A,A.T@Ri@z)
    if 'A' in who and ab is not None:
        Ri2=np.linalg.inv(M['Rabs']); g.add([('b','A')],Ri2,Ri2@ab)

def init(M,commons,locals_):
    g=Info()
    for a in commons: g.add_var((a,0),M['n']); g.add([(a,0)],np.linalg.inv(M['P0']))
    for r in locals_: g.add_var(('b',r),M['m']); g.add([('b',r)],np.linalg.inv(M['Pb']))
    return g

def step(g,M,t,commons,who,keep):
    if t>0:
        for a in commons:
            g.add_var((a,t),M['n']); dyn(g,M,(a,t-1),(a,t))
            if not keep: g.marg_out([(a,t-1)])
    meas(g,M,t,who)

def extend(M,keys,Y,y,wkeys):
    g=Info()
    for k in keys: g.add_var(k,M['n'])
    g.add(keys,Y,y); a=keys[0][0]
    for t in range(keys[-1][1]+1,wkeys[-1][1]+1):
        g.add_var((a,t),M['n']); dyn(g,M,(a,t-1),(a,t))
    return g.marginal(wkeys)

def run(M,sync,L):
    K=M['K']
    ex=init(M,[1,2],'ABK'); G={'A':init(M,[1],'A'),'B':init(M,[1,2],'B'),'K':init(M,[2],'K')}
    com={'A':[1],'B':[1,2],'K':[2]}
    ch={'AB':([(1,0)],np.linalg.inv(M['P0']),np.zeros(M['n'])),'BK':([(2,0)],np.linalg.inv(M['P0']),np.zeros(M['n']))}
    res=[]
    for t in range(K+1):
        step(ex,M,t,[1,2],'ABK',keep=False)
        for r in 'ABK': step(G[r],M,t,com[r],r,keep=True)
        if t not in sync: continue
        def exch(link,a,p,q,both=True):
            keys,Yc,yc=ch[link]; wk=[(a,s) for s in range(keys[0][1],t+1)]
            Cw=extend(M,keys,Yc,yc,wk)
            mp=G[p].marginal(wk); mq=G[q].marginal(wk)
            G[q].add(wk,mp[0]-Cw[0],mp[1]-Cw[1])
            if both: G[p].add(wk,mq[0]-Cw[0],mq[1]-Cw[1])
            Y1,y1=G[q].marginal(wk); Y2,_=G[p].marginal(wk)
            assert np.abs(Y1-Y2).max()<1e-8*np.abs(Y1).max()
            ch[link]=(wk,Y1,y1)
        exch('AB',1,'A','B'); exch('BK',2,'B','K'); exch('AB',1,'B','A',both=False)
        # marginalise old common states
        for link,a in [('AB',1),('BK',2)]:
            keys,Y,y=ch[link]; ws=keys[0][1]; kf=max(ws,t-L) if L is not None else ws
            drop=[(a,s) for s in range(ws,kf)]
            for r in 'ABK':
                if a in com[r]: G[r].marg_out(drop)
            kept=[(a,s) for s in range(kf,t+1)]
            Yk,yk=G['B'].marginal(kept); ch[link]=(kept,Yk,yk)
        for r in 'ABK':
            ks=[(a,t) for a in com[r]]+[('b',r)]
            Yr,yr=G[r].marginal(ks); Ye,ye=ex.marginal(ks)
            res.append((t,r)+compare(Yr,yr,Ye,ye))
    return res

if __name__=='__main__':
    N=int(sys.argv[1])
    for common in ['cv','rw']:
        for g in [1,2,5,20]:
            for L in [None,0]:
                acc={}
                for s in range(N):
                    M=model(common,np.random.default_rng(300+s),40)
                    sync=set(range(g,41,g))
                    for x in run(M,sync,L):
                        ph='first' if x[0]==g else 'later'
                        a=acc.setdefault((x[1],ph),[-np.inf,np.inf,0]); a[0]=max(a[0],x[2]);a[1]=min(a[1],x[3]);a[2]=max(a[2],x[4])
                for (r,ph),a in sorted(acc.items()):
                    print(f'{common} g={g:2d} L={str(L):4s} robot {r} {ph:5s} lmax {a[0]:.9f} lmin {a[1]:.9f} max|dmean| {a[2]:.1e}',flush=True)
