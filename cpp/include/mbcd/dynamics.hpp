// Dynamics terms of paper eq. 1 for an mbcd::Model, evaluated in a mbcd::Data.
//
// All functions are noexcept and do not allocate: the caller passes outputs of
// the right size (n, n x n or n x 14n); sizes are the caller's contract and are
// checked by the Python bindings, not here. Units: q rad, qd rad/s, qdd rad/s^2,
// torques N*m, momentum N*m*s.
#pragma once

#include "mbcd/model.hpp"

namespace mbcd {

/// Joint-space inertia matrix M(q) including the reflected rotor inertia J on
/// its diagonal (eq. 1). Writes the full symmetric n x n matrix.
void mass_matrix(const Model& model, Data& data, const ConstVectorRef& q, MatrixRef M) noexcept;

/// Generalized momentum p = M(q) qd (eq. 22).
void momentum(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
              VectorRef p) noexcept;

/// Generalized gravity g(q) (eq. 1).
void gravity(const Model& model, Data& data, const ConstVectorRef& q, VectorRef g) noexcept;

/// Coriolis and centrifugal torque C(q, qd) qd.
void coriolis(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
              VectorRef c) noexcept;

/// C(q, qd)^T qd, the term every momentum-based observer needs (eq. 23), for the
/// C that makes M_dot - 2C skew-symmetric. Computed analytically in O(n) as the
/// gradient of the kinetic energy, dT/dq = C^T qd: (C^T qd)_i = -S_i . (v_i x* H_i)
/// with H_i the momentum of the subtree of joint i (one forward pass of
/// velocities, one backward pass of momenta; no C matrix is formed).
void coriolis_transpose_qd(const Model& model, Data& data, const ConstVectorRef& q,
                           const ConstVectorRef& qd, VectorRef out) noexcept;

/// p = M(q) qd (eq. 22), C(q, qd)^T qd and g(q) in one pass: what every momentum-type
/// observer needs per step (eqs. 23, 25). One forward kinematics, then one backward
/// pass that sums each subtree's momentum H_i and gravity wrench G_i:
///   p_i = S_i . H_i + J_i qd_i,  (C^T qd)_i = -S_i . (v_i x* H_i),  g_i = S_i . G_i.
void momentum_terms(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
                    VectorRef p, VectorRef ctqd, VectorRef g) noexcept;

/// C(q, qd)^T qd by the paper's finite-difference scheme (eqs. 36-37):
/// M_dot qd = sum_i qd_i dM/dq_i qd with each dM/dq_i qd taken by a central
/// difference of rnea_0(q + step e_i, 0, qd) (the paper writes a forward
/// difference; central is second-order accurate for the same idea), minus
/// C qd = rnea_0(q, qd, 0). `step` in rad.
void coriolis_transpose_qd_fd(const Model& model, Data& data, const ConstVectorRef& q,
                              const ConstVectorRef& qd, VectorRef out, double step = 1e-6) noexcept;

/// Friction torque F(qd) = fv qd + fc s(qd) + fo [+ (fs - fc) exp(-(qd/vst)^2) s(qd)],
/// N*m: the one friction model (see Model for s and the optional Stribeck term).
/// Without the load-dependent term (mu |tau| s(qd)), which needs the joint torque.
void friction(const Model& model, const ConstVectorRef& qd, VectorRef f) noexcept;

/// The whole friction torque at a measured joint torque `tau` (N*m, e.g. K i):
/// F(qd) + mu |tau| s(qd) (see Model). The observers call this with their tau input.
void friction(const Model& model, const ConstVectorRef& qd, const ConstVectorRef& tau, VectorRef f) noexcept;

/// Inverse dynamics with rotor inertia and friction:
/// tau = M(q) qdd + C(q, qd) qd + F(qd) + g(q) (eq. 1 with tau_ext = 0); with load-dependent
/// friction, tau solves tau = x + mu |tau| s(qd) for the rest x: tau = x / (1 - mu s sign(x)).
void inverse_dynamics(const Model& model, Data& data, const ConstVectorRef& q,
                      const ConstVectorRef& qd, const ConstVectorRef& qdd, VectorRef tau) noexcept;

/// Regressor Y(q, qd, qdd), n x 14n, with Y pi = inverse_dynamics (eq. 2) for the
/// standard parameter vector pi of eq. 3.
void regressor(const Model& model, Data& data, const ConstVectorRef& q, const ConstVectorRef& qd,
               const ConstVectorRef& qdd, MatrixRef Y) noexcept;

}  // namespace mbcd
