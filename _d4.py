import numpy as np
from kinematics import load_geometry, default_machine_path
from kinematics import mechanism as M
from kinematics.linalg import solve3, inv3
g=load_geometry(default_machine_path())
rng=np.random.default_rng(0)
lo,hi=g.motor_stroke
c=M._pair_cos(g)
for t in range(300):
    z=rng.uniform(lo*0.5,hi*0.5,(1,3))
    l1,_=M._solve_lengths(g.pivots(z),c)
    ln,_=M._solve_lengths(g.pivots(np.repeat(z,2,0)),c)
    if not np.array_equal(l1[0],ln[0]): break
print(t, z)
def trace(pivots):
    out=[]
    d2 = np.sum((pivots[..., M._I, :] - pivots[..., M._J, :]) ** 2, axis=-1); out.append(('d2',d2[0].copy()))
    iso = np.sqrt(d2 / (2.0 * (1.0 - c))); l = 0.5 * (iso + iso[..., [2, 0, 1]]); out.append(('l0',l[0].copy()))
    rows=np.arange(3)
    for it in range(10):
        li, lj = l[..., M._I], l[..., M._J]
        r = li * li + lj * lj - 2.0 * c * li * lj - d2
        jac = np.zeros(l.shape[:-1] + (3, 3))
        jac[..., rows, M._I] = 2.0 * (li - c * lj)
        jac[..., rows, M._J] = 2.0 * (lj - c * li)
        iv=inv3(jac); out.append(('inv%d'%it, iv[0].copy())); out.append(('r%d'%it, r[0].copy()))
        step = solve3(jac, r); out.append(('step%d'%it, step[0].copy()))
        l = l - step
    return out
a=trace(g.pivots(z)); b=trace(g.pivots(np.repeat(z,2,0)))
for (n1,x),(n2,y) in zip(a,b):
    if not np.array_equal(x,y): print(n1, x-y); break
pv=g.pivots(z); d2 = np.sum((pv[..., M._I, :] - pv[..., M._J, :]) ** 2, axis=-1)
iso = np.sqrt(d2 / (2.0 * (1.0 - c))); l = 0.5 * (iso + iso[..., [2, 0, 1]])
rows=np.arange(3); li, lj = l[..., M._I], l[..., M._J]
r = li * li + lj * lj - 2.0 * c * li * lj - d2
jac = np.zeros(l.shape[:-1] + (3, 3)); jac[..., rows, M._I] = 2.0 * (li - c * lj); jac[..., rows, M._J] = 2.0 * (lj - c * li)
A=inv3(jac); 
e1=np.einsum("...ij,...j->...i",A,r); e2=np.einsum("...ij,...j->...i",np.repeat(A,2,0),np.repeat(r,2,0))
P=A*r[:,None,:]
print(e1, e2[0]); 
print('s1',(P[...,0]+P[...,1])+P[...,2]); print('s3',(P[...,0]+P[...,2])+P[...,1]); print('s2',P[...,0]+(P[...,1]+P[...,2]))
import math
def fma(a,b,c): 
    from fractions import Fraction as F
    return float(F(a)*F(b)+F(c))
for i in range(3):
    a=A[0,i]; bb=r[0]
    print(i, 'fma-seq', fma(a[2],bb[2],fma(a[1],bb[1],a[0]*bb[0])), 'fma2', fma(a[1],bb[1], fma(a[2],bb[2],a[0]*bb[0])))
print(A.ctypes.data%64, r.ctypes.data%64)
np.set_printoptions(precision=20)
print(repr(e1[0,0]), repr(e2[0,0]), repr(((P[...,0]+P[...,1])+P[...,2])[0,0]), repr(((P[...,0]+P[...,2])+P[...,1])[0,0]), repr((P[...,0]+(P[...,1]+P[...,2]))[0,0]))
print('---')
for n in (1,2,3):
  for oa in range(8):
    for ob in range(8):
        bufA=np.empty(9*n+oa); AA=bufA[oa:].reshape(n,3,3); AA[:]=A[0]
        bufb=np.empty(3*n+ob); bb=bufb[ob:].reshape(n,3); bb[:]=r[0]
        e=np.einsum("...ij,...j->...i",AA,bb)[0,0]
        if e!=e1[0,0]: print(n, oa, ob, AA.ctypes.data%64, bb.ctypes.data%64, repr(e))
