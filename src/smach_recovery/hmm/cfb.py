"""The scaled forward and backward recursions of :func:`.forward.forward_backward` in C (optional).

Both recursions are a loop over time whose step is a (n_t x K) @ (K x K) product for the
sequences still running -- a handful of numpy calls per step, which on 10-state models dominate
a fit (memoVB's local steps).  :func:`functions` compiles the two loops below once (through
:mod:`smach_recovery.cbuild`, cached per source) and returns them; without a compiler, or with
``SMACH_RECOVERY_NO_C=1``, it returns None and the numpy loops run.  The arithmetic is the numpy
loop's (products summed over j in order, the step's sum, one division per entry; ``-O2
-ffp-contract=off``): only the order of the matrix product's sums can differ from the BLAS
matmul's, so results agree to rounding (``test/unit/hmm/test_cfb.py``) and a non-finite step
propagates the same way (the caller's log-space fallback still sees it).
"""

import ctypes
import os

from .. import cbuild

__all__ = ["C_SOURCE", "functions", "status"]

C_SOURCE = r"""
/* alpha[0] given; for t >= 1, over the first n_run[t] sequences (sorted by decreasing length):
   alpha[t,i,:] = (alpha[t-1,i,:] @ P) * b[t,i,:], c[t,i] = its sum, alpha[t,i,:] /= c[t,i]. */
int smr_fb_forward(int T, int N, int K, const double *P, const double *b, const long *n_run,
                   double *alpha, double *c)
{
    for (int t = 1; t < T; t++) {
        const long n = n_run[t];
        for (long i = 0; i < n; i++) {
            const double *ap = alpha + ((long)(t - 1) * N + i) * K;
            double *at = alpha + ((long)t * N + i) * K;
            const double *bt = b + ((long)t * N + i) * K;
            double s = 0.0;
            for (int k = 0; k < K; k++) {
                double v = 0.0;
                for (int j = 0; j < K; j++) v += ap[j] * P[j * K + k];
                v = v * bt[k];
                at[k] = v;
                s += v;
            }
            c[(long)t * N + i] = s;
            for (int k = 0; k < K; k++) at[k] = at[k] / s;
        }
    }
    return 0;
}

/* bc[t] = b[t] * beta[t] / c[t] on entry (beta = 1); for t = T-2 .. 0, over the first n_back[t]
   sequences: beta[t,i,j] = sum_k bc[t+1,i,k] P[j,k], then bc[t,i,j] = b[t,i,j] beta[t,i,j] cinv[t,i]. */
int smr_fb_backward(int T, int N, int K, const double *P, const double *b, const double *cinv,
                    const long *n_back, double *beta, double *bc)
{
    for (int t = T - 2; t >= 0; t--) {
        const long n = n_back[t];
        for (long i = 0; i < n; i++) {
            const double *bn = bc + ((long)(t + 1) * N + i) * K;
            double *bt = beta + ((long)t * N + i) * K;
            double *bct = bc + ((long)t * N + i) * K;
            const double *bb = b + ((long)t * N + i) * K;
            const double ci = cinv[(long)t * N + i];
            for (int j = 0; j < K; j++) {
                double v = 0.0;
                for (int k = 0; k < K; k++) v += bn[k] * P[j * K + k];
                bt[j] = v;
                bct[j] = bb[j] * v * ci;
            }
        }
    }
    return 0;
}
"""

_P, _I = ctypes.c_void_p, ctypes.c_int
_SIGNATURES = {
    "smr_fb_forward": [_I, _I, _I, _P, _P, _P, _P, _P],
    "smr_fb_backward": [_I, _I, _I, _P, _P, _P, _P, _P, _P],
}
_CFLAGS = ("-O2", "-ffp-contract=off", "-shared", "-fPIC")
_STATE = {"tried": False, "fns": None, "why": "not loaded yet"}


def functions():
    """``{"smr_fb_forward": fn, "smr_fb_backward": fn}``, or None (numpy loops; :func:`status`)."""
    def make():
        target = cbuild.library_path("hmm_fb", C_SOURCE, *_CFLAGS)
        if not os.path.isfile(target):
            cbuild.compile_shared(target, C_SOURCE, _CFLAGS, ("-lm",), what="forward-backward recursion")
        return cbuild.load_functions(target, _SIGNATURES), target
    return cbuild.load_once(_STATE, "numpy recursion", "C recursion", make)


def status():
    """Why the C recursion is or is not in use (a sentence)."""
    return _STATE["why"]
