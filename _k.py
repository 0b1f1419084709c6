import numpy as np
from kinematics import load_geometry, default_machine_path, forward, inverse, home_pose
from kinematics.mechanism import forward_groups, inverse_rows
g=load_geometry(default_machine_path())
rng=np.random.default_rng(0)
lo,hi=g.motor_stroke
bad=0
for trial in range(200):
    n=rng.integers(1,30)
    za=rng.uniform(lo*0.5,hi*0.5,(n,3)); zb=za+rng.standard_normal((n,3))*1e-3*rng.choice([1,1e-3,0],size=(n,1))
    Z=np.stack([za,zb],1).reshape(-1,3); G=np.repeat(np.arange(n),2)
    tip,piv,l,rot,ok=forward_groups(g,Z,G)
    for k in range(n):
        P=forward(g,Z[2*k:2*k+2],strict=False,check_limits=False)
        for a,b in [(P.tip,tip[2*k:2*k+2]),(P.lengths,l[2*k:2*k+2]),(P.rotation,rot[2*k:2*k+2]),(P.ok,ok[2*k:2*k+2])]:
            if not np.array_equal(a,b,equal_nan=True): bad+=1; print(trial, k, n, type(a), np.max(np.abs(a-b)))
    tip,piv,l,rot,ok=forward_groups(g,za,np.arange(n))
    for k in range(n):
        P=forward(g,za[k:k+1],strict=False,check_limits=False)
        for a,b in [(P.tip,tip[k:k+1]),(P.lengths,l[k:k+1]),(P.rotation,rot[k:k+1]),(P.ok,ok[k:k+1])]:
            if not np.array_equal(a,b,equal_nan=True): bad+=1; print(trial, k, n, type(a), np.max(np.abs(a-b)))
    # inverse
    c=home_pose(g).tip
    x=c+rng.uniform(-0.05,0.05,(n,3)); h=inverse(g,x+rng.standard_normal((n,3))*1e-3, strict=False)[0]
    z,err=inverse_rows(g,x,h)
    for k in range(n):
        try: zr=inverse(g,x[k],initial=h[k],check_limits=False)
        except Exception as e: zr=None
        if zr is None: 
            if err[k]<=1e-12: bad+=1
        elif not np.array_equal(zr,z[k]): bad+=1; print('inv',k, zr-z[k])
print('mismatches',bad)
