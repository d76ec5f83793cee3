"""The physics-step loop of :class:`~.mj_engine.MjEngine` in C (optional, same numbers).

A control period is ``K`` MuJoCo steps; before each one the loop writes the interpolated
actuator set-points (and, when they are on, the arm's vibration forces and per-body external
wrenches) into ``mjData`` and after it copies the step's sensor row out.  In Python that is four
numpy calls around every ``mj_step`` -- at a 2 ms step about a fifth of the physics' own time.
:func:`load` compiles the same loop (:data:`C_SOURCE`, below) against the MuJoCo library the
``mujoco`` package ships (its headers and ``libmujoco.so``) with the system C compiler, once per
source and MuJoCo version, into a per-user cache (``$XDG_CACHE_HOME/smach_recovery`` or
``~/.cache/smach_recovery``; written to a temporary name and renamed into place, so concurrent
first uses never see a partial file), and calls it through ``ctypes`` on the pointers of the
Python objects (``MjModel._address``).

The same library holds the simulator's other hot paths, each the numbers of a Python / numpy /
scipy version that stays as the fallback: the control period's arm law (``smr_arm_period``: the
trajectory sample, the set-point filter and the impedance set-points), its contact sort
(``smr_contacts``), the record rows of an ``advance`` call (``smr_rows``), the read-outs' row
interpolation (``smr_interp``) and their first-order low-passes (``smr_lfilter1``, through
:func:`lfilter_order1`); :func:`function` returns each by name.

The arithmetic is the Python code's, operation for operation (``c_from + (j / K) (c_to -
c_from)``, compiled with ``-ffp-contract=off`` so no multiply-add is fused, and without merging
``sin`` / ``cos`` into ``sincos``): the sensor rows and streams are bit-identical
(``test/unit/sim/test_mj_loop.py``).  Without a compiler, headers or a writable cache the
simulator keeps the Python paths (``SMACH_RECOVERY_NO_C=1`` forces them); :func:`load` returns
None and :func:`status` says why.
"""

import ctypes
import os

import numpy as np
from scipy.signal import lfilter

from .. import cbuild

__all__ = ["C_SOURCE", "load", "function", "lfilter_order1", "status"]

C_SOURCE = r"""
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>

/* n steps of a control period of K steps, from its step k0.  ctrl ramps from c_from to c_to
   (nu each); qfrc: NULL or (n, na) generalised forces written at dof a0, the payload
   feed-forward added to its entry 2 (the carriage's z slide), and afterwards the dofs are left
   at 0 but for the payload; xfrc: NULL or (nb, n, 6) wrenches on the bodies xbody[nb], zeroed
   afterwards; rows: (n, nsensordata) out. */
int smr_step_period(const mjModel* m, mjData* d, int n, int k0, int K,
                    const double* c_from, const double* c_to,
                    const double* qfrc, int a0, int na, double payload,
                    const int* xbody, int nb, const double* xfrc,
                    double* rows) {
  const int nu = m->nu, ns = m->nsensordata;
  for (int k = 0; k < n; k++) {
    const double f = (double)(k0 + k + 1) / (double)K;
    for (int i = 0; i < nu; i++) {
      const double step = c_to[i] - c_from[i];
      const double ramp = f * step;
      d->ctrl[i] = c_from[i] + ramp;
    }
    if (qfrc) {
      memcpy(d->qfrc_applied + a0, qfrc + (size_t)k * na, sizeof(double) * na);
      d->qfrc_applied[a0 + 2] = qfrc[(size_t)k * na + 2] + payload;
    }
    for (int b = 0; b < nb; b++)
      memcpy(d->xfrc_applied + 6 * (size_t)xbody[b], xfrc + ((size_t)b * n + k) * 6, sizeof(double) * 6);
    mj_step(m, d);
    memcpy(rows + (size_t)k * ns, d->sensordata, sizeof(double) * ns);
  }
  for (int b = 0; b < nb; b++) memset(d->xfrc_applied + 6 * (size_t)xbody[b], 0, sizeof(double) * 6);
  if (qfrc) {
    memset(d->qfrc_applied + a0, 0, sizeof(double) * na);
    d->qfrc_applied[a0 + 2] = payload;
  }
  return 0;
}

/* ---- the record rows of an advance call (MjSimulator._rows, then the ACC columns), in the
   same operations: table (n + 1 rows of `stride` doubles; row 0 is the previous call's last row)
   gets rows 1..n from the sensor rows sd (n, ns).  so: the sensor layout's offsets (tool state 13,
   ft_force 3 + ft_torque 3, finger_pos 2, pad_touch 2, arm_force 3 used); grip (n, ng): the
   gripper's columns MOVING..GRASP; gate (n); the columns: POS..ANG 0-12, ACC 13-15, FT 16-21,
   EPW 22-27, WIDTH 28, GFORCE 29, MOVING.. 30.  The endpoint torque rotates the FT torque about
   the tool by R(q) = (the quadratic form of q) / |q|^2, its sums in the order of the products
   q_i q_j (ww xx yy zz wx wy wz xy xz yz), then R tau as ((R0 t0 + R1 t1) + R2 t2). */
int smr_rows(const double* sd, int n, int ns, const int* so, const double* grip, int ng, const double* gate,
             double payload, double off, double dt, double* table, int stride) {
  const int st = so[0], ftf = so[1], fgp = so[2], pad = so[3], arm = so[4];
  for (int k = 0; k < n; k++) {
    const double* s = sd + (size_t)k * ns;
    double* r = table + (size_t)(k + 1) * stride;
    const double* prev = r - stride;
    int i;
    for (i = 0; i < 13; i++) r[i] = s[st + i];
    for (i = 0; i < 3; i++) r[13 + i] = (r[7 + i] - prev[7 + i]) / dt;
    for (i = 0; i < 6; i++) r[16 + i] = -s[ftf + i];
    r[22] = -s[arm]; r[23] = -s[arm + 1]; r[24] = -s[arm + 2];
    r[24] = r[24] - payload;
    const double w = s[st + 3], x = s[st + 4], y = s[st + 5], z = s[st + 6];
    const double ww = w * w, xx = x * x, yy = y * y, zz = z * z, wx = w * x, wy = w * y, wz = w * z,
                 xy = x * y, xz = x * z, yz = y * z;
    const double n2 = ((ww + xx) + yy) + zz;
    double R[9];
    R[0] = (((ww + xx) - yy) - zz) / n2;
    R[1] = (-2 * wz + 2 * xy) / n2;
    R[2] = (2 * wy + 2 * xz) / n2;
    R[3] = (2 * wz + 2 * xy) / n2;
    R[4] = (((ww - xx) + yy) - zz) / n2;
    R[5] = (-2 * wx + 2 * yz) / n2;
    R[6] = (-2 * wy + 2 * xz) / n2;
    R[7] = (2 * wx + 2 * yz) / n2;
    R[8] = (((ww - xx) - yy) + zz) / n2;
    const double* ft = r + 16;
    const double t0 = ft[3] + off * ft[1], t1 = ft[4] - off * ft[0], t2 = ft[5];
    for (i = 0; i < 3; i++) r[25 + i] = (R[3 * i] * t0 + R[3 * i + 1] * t1) + R[3 * i + 2] * t2;
    r[28] = s[fgp] + s[fgp + 1];
    r[29] = (s[pad] + s[pad + 1]) / 2.0;
    r[29] = r[29] * gate[k];
    for (i = 0; i < ng; i++) r[30 + i] = grip[(size_t)k * ng + i];
  }
  return 0;
}

/* ---- read-out helpers: streams.interp_index + interp_rows, and scipy's lfilter of order 1 ----
   out (k, ncols): the rows of table (nrows, ncols) interpolated at stamps ts (k), rows at t0 + j dt:
   x = (ts - t0) / dt, i = clip(floor(x + 1e-9), 0, nrows - 2), f = clip(x - i, 0, 1) (numpy's
   maximum / minimum: NaN passes), a + (b - a) f. */
int smr_interp(const double* table, int nrows, int ncols, const double* ts, int k, double t0, double dt,
               double* out) {
  for (int j = 0; j < k; j++) {
    const double x = (ts[j] - t0) / dt;
    long i = (long)floor(x + 1e-9);
    if (i < 0) i = 0;
    if (i > nrows - 2) i = nrows - 2;
    double f = x - (double)i;
    f = (f >= 0.0 || f != f) ? f : 0.0;
    f = (f <= 1.0 || f != f) ? f : 1.0;
    const double *a = table + (size_t)i * ncols, *b = a + ncols;
    double* o = out + (size_t)j * ncols;
    for (int c = 0; c < ncols; c++) o[c] = a[c] + (b[c] - a[c]) * f;
  }
  return 0;
}

/* y = lfilter([b0, b1], [1, a1], x, axis=0, zi=z) on the ncol columns of x (n, ncol), as scipy's
   direct form II transposed does it: y = z + b0 x; z = x b1 - y a1.  z (ncol) in/out. */
int smr_lfilter1(const double* x, int n, int ncol, double b0, double b1, double a1, double* z, double* y) {
  for (int c = 0; c < ncol; c++) {
    double zc = z[c];
    for (int k = 0; k < n; k++) {
      const double xk = x[(size_t)k * ncol + c];
      const double yk = zc + b0 * xk;
      zc = xk * b1 - yk * a1;
      y[(size_t)k * ncol + c] = yk;
    }
    z[c] = zc;
  }
  return 0;
}

/* ---- the period's contacts, sorted as MjSimulator._classify_contacts sorts them (elliptic
   cones; the contact order and Python's sums).  robot[ngeom]: 1 for the robot's geoms; owner[ngeom]:
   the object index of a geom or -1; held: the held object's index or -1.  f (6) out: the
   environment's force on the robot, then on the held object (base frame); touch (2) out: bit i
   set when pad 0 / pad 1 presses on object i with more than sqrt(touch2) N. */
int smr_contacts(const mjData* d, const int* robot, const int* owner, int pad0, int pad1, int held,
                 double touch2, double* f, int* touch) {
  double t0 = 0.0, t1 = 0.0, t2 = 0.0, s0 = 0.0, s1 = 0.0, s2 = 0.0;
  touch[0] = touch[1] = 0;
  for (int i = 0; i < d->ncon; i++) {
    const mjContact* c = d->contact + i;
    const int a = c->efc_address;
    if (a < 0 || c->exclude != 0) continue;
    const double fn = d->efc_force[a];
    double ta = 0.0, tb = 0.0;
    if (c->dim > 1) { ta = d->efc_force[a + 1]; tb = d->efc_force[a + 2]; }
    const double* r = c->frame;                 /* rows: normal, tangent 1, tangent 2 */
    const double f0 = r[0] * fn + r[3] * ta + r[6] * tb;
    const double f1 = r[1] * fn + r[4] * ta + r[7] * tb;
    const double f2 = r[2] * fn + r[5] * ta + r[8] * tb;
    const int g1 = c->geom[0], g2 = c->geom[1];
    const int r1 = robot[g1], r2 = robot[g2];
    if (r1 && r2) continue;
    if (r1 || r2) {
      int rg, og;
      double x, y, z;                           /* the force on the robot geom */
      if (r1) { rg = g1; og = g2; x = -f0; y = -f1; z = -f2; }
      else { rg = g2; og = g1; x = f0; y = f1; z = f2; }
      const int o = owner[og];
      if (o >= 0 && (rg == pad0 || rg == pad1) && x * x + y * y + z * z > touch2)
        touch[rg == pad0 ? 0 : 1] |= 1 << o;
      if (o < 0 || o != held) { t0 += x; t1 += y; t2 += z; }
    } else if (held >= 0) {
      const int n1 = owner[g1], n2 = owner[g2];
      if (n2 == held && n1 != held) { s0 += f0; s1 += f1; s2 += f2; }
      else if (n1 == held && n2 != held) { s0 -= f0; s1 -= f1; s2 -= f2; }
    }
  }
  f[0] = t0; f[1] = t1; f[2] = t2; f[3] = s0; f[4] = s1; f[5] = s2;
  return 0;
}

/* ---- the arm's control law of one period: CartesianArm.step_setpoint (sim/arm.py) and then
   MjEngine.arm_ctrl (sim/mj_engine.py), operation for operation as Python evaluates them
   (left to right, no fused multiply-add; Python's min / max / float %). */
static double py_min(double a, double b) { return (b < a) ? b : a; }
static double py_max(double a, double b) { return (b > a) ? b : a; }
static double py_mod(double a, double b) {          /* CPython's float_rem */
  double r = fmod(a, b);
  if (r != 0.0) { if ((b < 0) != (r < 0)) r += b; } else r = copysign(0.0, b);
  return r;
}
static void qmul(const double* a, const double* b, double* o) {
  o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}
static void clip_norm(double* v, double limit) {
  double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (n > limit) { double k = limit / n; v[0] = v[0] * k; v[1] = v[1] * k; v[2] = v[2] * k; }
}
static void rotvec(const double* q, double* o) {
  double w = q[0], x = q[1], y = q[2], z = q[3];
  if (w < 0) { w = -w; x = -x; y = -y; z = -z; }
  double s = sqrt(x * x + y * y + z * z);
  if (s < 1e-12) { o[0] = 2 * x; o[1] = 2 * y; o[2] = 2 * z; return; }
  double k = 2 * atan2(s, w) / s;
  o[0] = k * x; o[1] = k * y; o[2] = k * z;
}

/* io (44): in ref p_r q_r v_r w_r [0:13]; in/out set-point pc vc qc wc [13:26]; in the previous
   actuator set-points [26:32]; in/out the last rates [32:38] (in only if has_last); out the
   actuator set-points [38:44].  prm (37): kp kd ff amax vmax aamax avmax dt | L wrist_home(3)
   q_home_inv(4) R_home(9, row-major) ff(6) fa(6). */
static void slerp(const double* a, const double* b, double s, double* q) {   /* arm.py _slerp */
  const double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  int i;
  if (d > 0.9995) {
    for (i = 0; i < 4; i++) q[i] = a[i] + s * (b[i] - a[i]);
  } else {
    const double th = acos(py_max(-1.0, py_min(1.0, d)));
    const double sa = sin((1 - s) * th), sb = sin(s * th);
    for (i = 0; i < 4; i++) q[i] = sa * a[i] + sb * b[i];
  }
  const double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (i = 0; i < 4; i++) q[i] = q[i] / n;
}

/* Trajectory.sample (sim/arm.py) at t into ref (13): traj = t[n] p[n][3] q[n][4] v[n][3] w[n][3]. */
static void traj_sample(const double* traj, int n, double t_end, double t, double* ref) {
  const double *T = traj, *P = traj + n, *Q = traj + 4 * n, *V = traj + 8 * n, *W = traj + 11 * n;
  int i, j;
  if (t >= t_end || n < 2) {
    i = n - 1;
    for (j = 0; j < 3; j++) ref[j] = P[3 * i + j];
    for (j = 0; j < 4; j++) ref[3 + j] = Q[4 * i + j];
    for (j = 0; j < 3; j++) { ref[7 + j] = V[3 * i + j]; ref[10 + j] = W[3 * i + j]; }
    return;
  }
  int lo = 0, hi = n;                           /* bisect_right(T, t) */
  while (lo < hi) { int mid = (lo + hi) / 2; if (t < T[mid]) hi = mid; else lo = mid + 1; }
  i = lo - 1;
  if (i < 0) {
    for (j = 0; j < 3; j++) ref[j] = P[j];
    for (j = 0; j < 4; j++) ref[3 + j] = Q[j];
    for (j = 0; j < 3; j++) { ref[7 + j] = V[3 * (n - 1) + j]; ref[10 + j] = W[3 * (n - 1) + j]; }
    return;
  }
  const double s = (t - T[i]) / (T[i + 1] - T[i]);
  for (j = 0; j < 3; j++) ref[j] = P[3 * i + j] + s * (P[3 * (i + 1) + j] - P[3 * i + j]);
  slerp(Q + 4 * i, Q + 4 * (i + 1), s, ref + 3);
  for (j = 0; j < 3; j++) { ref[7 + j] = V[3 * i + j]; ref[10 + j] = W[3 * i + j]; }
}

/* traj: NULL (the reference is in io[0:13]) or a trajectory of n waypoints sampled at t. */
int smr_arm_period(double* io, const double* prm, int has_last, const double* traj, int n, double t_end,
                   double t) {
  if (traj) traj_sample(traj, n, t_end, t, io);
  const double *pr = io, *qr = io + 3, *vr = io + 7, *wr = io + 10;
  double *pc = io + 13, *vc = io + 16, *qc = io + 19, *wc = io + 23;
  const double kp = prm[0], kd = prm[1], ff = prm[2], dt = prm[7];
  double a[3], e[3], cq[4], t4[4];
  int i;
  for (i = 0; i < 3; i++) a[i] = kp * (pr[i] - pc[i]) + kd * (ff * vr[i] - vc[i]);
  clip_norm(a, prm[3]);
  for (i = 0; i < 3; i++) vc[i] = vc[i] + a[i] * dt;
  clip_norm(vc, prm[4]);
  for (i = 0; i < 3; i++) pc[i] = pc[i] + vc[i] * dt;
  cq[0] = qc[0]; cq[1] = -qc[1]; cq[2] = -qc[2]; cq[3] = -qc[3];
  qmul(qr, cq, t4);
  rotvec(t4, e);
  for (i = 0; i < 3; i++) a[i] = kp * e[i] + kd * (ff * wr[i] - wc[i]);
  clip_norm(a, prm[5]);
  for (i = 0; i < 3; i++) wc[i] = wc[i] + a[i] * dt;
  clip_norm(wc, prm[6]);
  {                                                    /* _exp_step(qc, wc, dt) */
    double wx = wc[0] * dt, wy = wc[1] * dt, wz = wc[2] * dt;
    double ang = sqrt(wx * wx + wy * wy + wz * wz);
    if (!(ang < 1e-12)) {
      double s = sin(ang / 2) / ang, dq[4], o[4];
      dq[0] = cos(ang / 2); dq[1] = wx * s; dq[2] = wy * s; dq[3] = wz * s;
      qmul(dq, qc, o);
      double n = sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3]);
      qc[0] = o[0] / n; qc[1] = o[1] / n; qc[2] = o[2] / n; qc[3] = o[3] / n;
    }
  }
  /* arm_ctrl(pc, qc, vc, wc, previous, dt) */
  const double L = prm[8], *wh = prm + 9, *hi = prm + 12, *Rh = prm + 16, *ffv = prm + 25, *fa = prm + 31;
  const double qw = qc[0], qx = qc[1], qy = qc[2], qz = qc[3];
  const double r0 = L * 2 * (qx * qz + qw * qy);
  const double r1 = L * 2 * (qy * qz - qw * qx);
  const double r2 = L * (1 - 2 * (qx * qx + qy * qy));
  const double hw = hi[0], hx = hi[1], hy = hi[2], hz = hi[3];
  const double mw = hw * qw - hx * qx - hy * qy - hz * qz;
  const double mx = hw * qx + hx * qw + hy * qz - hz * qy;
  const double my = hw * qy - hx * qz + hy * qw + hz * qx;
  const double mz = hw * qz + hx * qy - hy * qx + hz * qw;
  const double m20 = 2 * (mx * mz - mw * my);
  double b = asin(py_max(-1.0, py_min(1.0, -m20)));
  double aa = atan2(2 * (mx * my + mw * mz), 1 - 2 * (my * my + mz * mz));
  double c = atan2(2 * (my * mz + mw * mx), 1 - 2 * (mx * mx + my * my));
  const double *prev = io + 26, pi = 3.141592653589793, two_pi = 2 * 3.141592653589793;
  aa = prev[3] + py_mod(aa - prev[3] + pi, two_pi) - pi;
  b = prev[4] + py_mod(b - prev[4] + pi, two_pi) - pi;
  c = prev[5] + py_mod(c - prev[5] + pi, two_pi) - pi;
  const double w0 = wc[0], w1 = wc[1], w2 = wc[2];
  const double wl0 = Rh[0] * w0 + Rh[3] * w1 + Rh[6] * w2;
  const double wl1 = Rh[1] * w0 + Rh[4] * w1 + Rh[7] * w2;
  const double wl2 = Rh[2] * w0 + Rh[5] * w1 + Rh[8] * w2;
  const double ca = cos(aa), sa = sin(aa), cb = cos(b), sb = sin(b);
  double da, db, dc;
  if (fabs(cb) > 1e-6) {
    dc = (ca * wl0 + sa * wl1) / cb;
    db = -sa * wl0 + ca * wl1;
    da = wl2 + sb * dc;
  } else {
    da = db = dc = 0.0;
  }
  double pos[6], rates[6];
  pos[0] = pc[0] - r0 - wh[0]; pos[1] = pc[1] - r1 - wh[1]; pos[2] = pc[2] - r2 - wh[2];
  pos[3] = aa; pos[4] = b; pos[5] = c;
  rates[0] = vc[0] - (w1 * r2 - w2 * r1);
  rates[1] = vc[1] - (w2 * r0 - w0 * r2);
  rates[2] = vc[2] - (w0 * r1 - w1 * r0);
  rates[3] = da; rates[4] = db; rates[5] = dc;
  double *last = io + 32, *out = io + 38;
  for (i = 0; i < 6; i++) {
    if (has_last && dt != 0.0)
      out[i] = pos[i] + ffv[i] * rates[i] + fa[i] * (rates[i] - last[i]) / dt;
    else
      out[i] = pos[i] + ffv[i] * rates[i];
    last[i] = rates[i];
  }
  return 0;
}
"""

_STATE = {"tried": False, "fns": None, "why": "not loaded yet"}

_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
#: the compiled functions and their argument types
_SIGNATURES = {
    "smr_step_period": [_P, _P, _I, _I, _I, _P, _P, _P, _I, _I, _D, _P, _I, _P, _P],
    "smr_arm_period": [_P, _P, _I, _P, _I, _D, _D],
    "smr_contacts": [_P, _P, _P, _I, _I, _I, _D, _P, _P],
    "smr_rows": [_P, _I, _I, _P, _P, _I, _P, _D, _D, _D, _P, _I],
    "smr_interp": [_P, _I, _I, _P, _I, _D, _D, _P],
    "smr_lfilter1": [_P, _I, _I, _D, _D, _D, _P, _P],
}


def status():
    """Why the C loop is or is not in use (a sentence)."""
    return _STATE["why"]


# no fused multiply-add, and sin / cos not merged into sincos: Python's operations, one by one
_CFLAGS = ("-O2", "-ffp-contract=off", "-fno-builtin-sin", "-fno-builtin-cos", "-shared", "-fPIC")


def _library_path(mujoco_dir, version):
    # the source, the flags and the MuJoCo install it links to (its path is the library's rpath)
    return cbuild.library_path(f"mj_loop-{version}", C_SOURCE, version, mujoco_dir, *_CFLAGS)


def _build(target, mujoco_dir, libname):
    cbuild.compile_shared(target, C_SOURCE, _CFLAGS + ("-I", os.path.join(mujoco_dir, "include")),
                          ("-L", mujoco_dir, f"-l:{libname}", "-lm", f"-Wl,-rpath,{mujoco_dir}"),
                          what="C step loop")


def load():
    """The compiled step function, or None (the Python loop is used; :func:`status` says why)."""
    def make():
        import mujoco
        mujoco_dir = os.path.dirname(mujoco.__file__)
        version = mujoco.__version__
        libs = [f for f in os.listdir(mujoco_dir) if f.startswith("libmujoco.so")]
        if not libs or not os.path.isfile(os.path.join(mujoco_dir, "include", "mujoco", "mujoco.h")):
            raise OSError(f"the mujoco package in {mujoco_dir} has no libmujoco.so or headers")
        target = _library_path(mujoco_dir, version)
        if not os.path.isfile(target):
            _build(target, mujoco_dir, sorted(libs)[0])
        return cbuild.load_functions(target, _SIGNATURES), target
    fns = cbuild.load_once(_STATE, "Python step loop", "C step loop", make)
    return None if fns is None else fns["smr_step_period"]


def function(name):
    """The compiled function ``name`` of :data:`C_SOURCE` (one of :data:`_SIGNATURES`: the step
    loop ``smr_step_period``, the control law ``smr_arm_period``, the contact sort
    ``smr_contacts``, the record rows ``smr_rows``, the read-outs' ``smr_interp`` and
    ``smr_lfilter1``), or None when the C loop is not in use."""
    if name not in _SIGNATURES:
        raise KeyError(f"mj_loop has no function {name!r}; known: {sorted(_SIGNATURES)}")
    load()
    return (_STATE.get("fns") or {}).get(name)


def lfilter_order1(fn, b, a, x, zi):
    """``scipy.signal.lfilter(b, a, x, axis=0, zi=zi)[0]`` for a first-order filter (``a = [1,
    a1]``, ``b = [b0]`` or ``[b0, b1]``) on the columns of a float64 ``x`` (n, c), through the
    compiled ``smr_lfilter1`` ``fn`` when given (the same numbers) or scipy."""
    if fn is None or not x.flags.c_contiguous or x.dtype != np.float64:
        return lfilter(b, a, x, axis=0, zi=zi)[0]
    z = np.array(zi, dtype=np.float64).reshape(-1)          # a copy: the filter carries it on
    out = np.empty_like(x)
    fn(x.ctypes.data, x.shape[0], x.shape[1], float(b[0]), float(b[1]) if len(b) > 1 else 0.0, float(a[1]),
       z.ctypes.data, out.ctypes.data)
    return out
