import numpy as np
rng=np.random.default_rng(5)
N=200000
A=rng.standard_normal((N,3,3))*np.exp(rng.standard_normal((N,3,3))*3); b=rng.standard_normal((N,3))*np.exp(rng.standard_normal((N,3))*3)
eN=np.einsum("...ij,...j->...i",A,b)
e2=np.concatenate([np.einsum("...ij,...j->...i",A[k:k+2],b[k:k+2]) for k in range(0,2000,2)])
e1=np.concatenate([np.einsum("...ij,...j->...i",A[k:k+1],b[k:k+1]) for k in range(2000)])
print('N vs 2', np.array_equal(eN[:2000],e2), 'N vs 1', np.array_equal(eN[:2000],e1))
P=A*b[:,None,:]
s1=(P[...,0]+P[...,1])+P[...,2]; s3=(P[...,0]+P[...,2])+P[...,1]; s2=P[...,0]+(P[...,1]+P[...,2])
for name,s in [('s1',s1),('s2',s2),('s3',s3)]:
    print(name, 'N', np.mean(s==eN), '1', np.mean(s[:2000]==e1))
