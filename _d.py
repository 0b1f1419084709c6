import numpy as np
from kinematics import load_geometry, default_machine_path, forward
from kinematics.mechanism import forward_groups
g=load_geometry(default_machine_path())
rng=np.random.default_rng(0)
lo,hi=g.motor_stroke
cnt={}
for trial in range(200):
    n=rng.integers(1,30)
    za=rng.uniform(lo*0.5,hi*0.5,(n,3)); zb=za+rng.standard_normal((n,3))*1e-3*rng.choice([1,1e-3,0],size=(n,1))
    Z=np.stack([za,zb],1).reshape(-1,3); G=np.repeat(np.arange(n),2)
    tip,piv,l,rot,ok=forward_groups(g,Z,G)
    for k in range(n):
        P=forward(g,Z[2*k:2*k+2],strict=False,check_limits=False)
        if not np.array_equal(P.lengths,l[2*k:2*k+2]): cnt['pair']=cnt.get('pair',0)+1
    tip,piv,l,rot,ok=forward_groups(g,za,np.arange(n))
    for k in range(n):
        P=forward(g,za[k:k+1],strict=False,check_limits=False)
        if not np.array_equal(P.lengths,l[k:k+1]): cnt['single']=cnt.get('single',0)+1
        P2=forward(g,za[k:k+1].repeat(2,0),strict=False,check_limits=False)
        if not np.array_equal(P2.lengths[:1],l[k:k+1]): cnt['dup']=cnt.get('dup',0)+1
print(cnt)
