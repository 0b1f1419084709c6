import numpy as np
from kinematics import load_geometry, default_machine_path
from kinematics import mechanism as M
g=load_geometry(default_machine_path())
rng=np.random.default_rng(0)
lo,hi=g.motor_stroke
c=M._pair_cos(g)
res={}
for t in range(300):
    z=rng.uniform(lo*0.5,hi*0.5,(1,3))
    l1,_=M._solve_lengths(g.pivots(z),c)
    for n in (2,3,4,5,8):
        ln,_=M._solve_lengths(g.pivots(np.repeat(z,n,0)),c)
        res[n]=res.get(n,0)+int(not np.array_equal(l1[0],ln[0]))
        res[(n,'rows')]=res.get((n,'rows'),0)+int(not np.all(ln==ln[0]))
print(res)
