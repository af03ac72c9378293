#!/usr/bin/env python3
"""The reset walk of tests/policy_iteration.rs (N = 3000, R = 0.01), solved exactly: policy
iteration with every policy evaluated by a sparse LU solve (scipy), independently of hybridc.
A move past N is blocked (the state stays), as in hybridc. Prints the improvement steps and
the values at x = 0, 1500 and 2999 that the test pins.

Usage: python3 tests/policy_iteration/reference.py (needs numpy and scipy)
"""
import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spl
N=3000; R=0.01; n=N+1
def mats():
    out=[]
    x=np.arange(n)
    # walk
    rows=[x,x]; cols=[np.minimum(x+1,N), np.maximum(x-1,0)]; vals=[np.full(n,.6),np.full(n,.4)]
    out.append((rows,cols,vals,1.0))
    # run: x+3 blocked past N -> stays (blocked moves stay)
    up=np.where(x+3<=N, x+3, x)
    out.append(([x,x,x],[up,x,np.zeros(n,int)],[np.full(n,.7),np.full(n,.3-R),np.full(n,R)],1.0))
    out.append(([x,x],[np.full(n,N),np.zeros(n,int)],[x/N,1-x/N],5.0))
    M=[]
    for rows,cols,vals,c in out:
        M.append((sp.csr_matrix((np.concatenate(vals),(np.concatenate(rows),np.concatenate(cols))),shape=(n,n)),c))
    return M
M=mats(); tgt=np.zeros(n,bool); tgt[N]=True
pol=np.zeros(n,int)
for it in range(100):
    P=sp.csr_matrix((n,n)); c=np.zeros(n)
    for a,(m,ca) in enumerate(M):
        sel=(pol==a)&~tgt
        P=P+sp.diags(sel.astype(float))@m; c+=sel*ca
    v=spl.spsolve((sp.eye(n)-P).tocsc(),c)
    q=np.stack([ca+m@v for m,ca in M]); q[:,tgt]=0
    new=np.where(q[pol,np.arange(n)]<=q.min(0)+1e-12, pol, q.argmin(0))
    if (new==pol).all(): break
    pol=new
print(it, repr(v[0]), repr(v[1500]), repr(v[2999]))
