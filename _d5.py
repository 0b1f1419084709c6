import numpy as np
from kinematics import load_geometry, default_machine_path
from kinematics import mechanism as M
from kinematics.linalg import solve3, inv3, _numeric
g=load_geometry(default_machine_path())
c=M._pair_cos(g)
z=np.array([[ 0.05156765, -0.07442687 , 0.02489361]])
rng=np.random.default_rng(0)
lo,hi=g.motor_stroke
for t in range(284): z=rng.uniform(lo*0.5,hi*0.5,(1,3))
def one(pivots):
    d2 = np.sum((pivots[..., M._I, :] - pivots[..., M._J, :]) ** 2, axis=-1)
    iso = np.sqrt(d2 / (2.0 * (1.0 - c))); l = 0.5 * (iso + iso[..., [2, 0, 1]])
    rows=np.arange(3); li, lj = l[..., M._I], l[..., M._J]
    r = li * li + lj * lj - 2.0 * c * li * lj - d2
    jac = np.zeros(l.shape[:-1] + (3, 3)); jac[..., rows, M._I] = 2.0 * (li - c * lj); jac[..., rows, M._J] = 2.0 * (lj - c * li)
    return jac, r
j1,r1=one(g.pivots(z)); j2,r2=one(g.pivots(np.repeat(z,2,0)))
print(np.array_equal(j1[0],j2[0]), np.array_equal(r1[0],r2[0]), r1.strides, r2.strides, r1.flags.c_contiguous, r2.flags.c_contiguous, r1.dtype)
s1=solve3(j1,r1); s2=solve3(j2,r2); print(s1[0]-s2[0])
i1=inv3(j1); i2=inv3(j2); print(np.array_equal(i1[0],i2[0]), i1.strides, i2.strides)
print(np.einsum("...ij,...j->...i",i1,r1)[0]-np.einsum("...ij,...j->...i",i2,r2)[0])
print(np.einsum("...ij,...j->...i",i1,r1.copy())[0]-np.einsum("...ij,...j->...i",i2,r2.copy())[0])
print(np.einsum("...ij,...j->...i",i1.copy(),r1.copy())[0]-np.einsum("...ij,...j->...i",i2.copy(),r2.copy())[0])
print(r1.ctypes.data%64, r2.ctypes.data%64, i1.ctypes.data%64, i2.ctypes.data%64, r1.base is None, r2.base is None)
