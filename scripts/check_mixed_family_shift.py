#!/usr/bin/python3
"""check_mixed_family_shift.py — 1D evidence for docs/RESULTS.md ("Bake ↔ solver consistency"):
with the convention texel value -> finest scaling coefficient, a Haar box V times coif2/sym4
L and rho (built from the same texels) integrates to something far from the pixel sum,
because phi_{L,x} of coif2/sym4 is centred ~4 texels from x.  Needs numpy and pywt."""
import numpy as np, pywt
N=32; R=256                       # texels, samples per texel
u=(np.arange(N*R)+0.5)/(N*R)
def fn(vals, w):
    """function on [0,1) periodized: sum_x c_x * 2^{L/2} phi(N u - x), c_x = vals_x / sqrt(N)"""
    if w=='haar':
        return np.repeat(vals, R)
    phi,x=pywt.Wavelet(w).wavefun(level=14)[0], pywt.Wavelet(w).wavefun(level=14)[-1]
    out=np.zeros(N*R)
    for k in range(N):
        t=(N*u - k) % N           # periodized argument
        out += vals[k]*np.interp(t, x, phi, left=0, right=0)
    return out
V=np.zeros(N); V[5:17]=1.0
Lt=1+0.5*np.sin(2*np.pi*np.arange(N)/N*2)
Rt=np.exp(-((np.arange(N)-12)/4.0)**2)
pix=(V*Lt*Rt).mean()
for fv,fl in [('haar','haar'),('haar','coif2'),('coif2','coif2'),('haar','sym4'),('haar','db2')]:
    val=(fn(V,fv)*fn(Lt,fl)*fn(Rt,fl)).mean()
    print("V %-5s L,rho %-5s integral %.5f pixel sum %.5f rel err %.3f"%(fv,fl,val,pix,abs(val-pix)/pix))
