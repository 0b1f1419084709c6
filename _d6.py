import numpy as np
rng=np.random.default_rng(5)
for n in (1,2,3,5,50,1000):
    A=rng.standard_normal((n,3,3))*np.exp(rng.standard_normal((n,3,3))*3); b=rng.standard_normal((n,3))*np.exp(rng.standard_normal((n,3))*3)
    bF=np.asfortranarray(b); 
    for name,bb in (('C',b),('F',bF)):
        e=np.einsum("...ij,...j->...i",A,bb)
        P=A*b[:,None,:]
        s1=(P[...,0]+P[...,1])+P[...,2]; s3=(P[...,0]+P[...,2])+P[...,1]
        print(n,name,bb.strides, np.mean(e==s1), np.mean(e==s3))
