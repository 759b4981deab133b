// biodyn native kernel: optimal (weighted least-squares) accelerations + bottom-up inverse dynamics, all frames in
// one call, for a Pinocchio tree whose first joint is a free-flyer and all other joints are spherical (the
// 18-segment, 57-DOF model of biodyn.models.segments18). C ABI, loaded with ctypes by biodyn._native.
//
// Per frame k (see biodyn.estimation.optimal3d for the definitions):
//   tau_s = rnea(q, v, a~) - sum_i J_i^T f_i        (pinocchio::rnea; external loads on the support paths)
//   r     = tau_s[0:6]                              (base residual before)
//   B     = M[0:6, :]  = X0^T oYc_j oS_j            (composite inertias in the world frame, joint columns)
//   S     = Sigma_b + B D B^T,  mu = S^-1 r         (6x6 Cholesky)
//   da    = -D B^T mu,  a* = a~ + da
//   tau*  = tau_s + M da                            (one zero-velocity, zero-gravity pass over the tree)
// Outputs also the pelvis rotation R0 and each joint's moment in ground (R_j tau_j angular part), which the
// Python side needs for the ground residual and the absolute segment torques.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <Eigen/Cholesky>

#include <cstring>
#include <memory>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#ifndef BIODYN_KERNEL_HASH
#define BIODYN_KERNEL_HASH "unknown"
#endif

using pinocchio::Force;
using pinocchio::Inertia;
using pinocchio::Model;
using pinocchio::Data;
using pinocchio::Motion;
using pinocchio::SE3;
typedef Eigen::Map<const Eigen::VectorXd> CVec;

namespace {

struct Kernel
{
  Model model;
  std::vector<int> nvj;  // velocity width of each joint (index = joint id; 0 for the universe)
};

// world joint motion columns oS (6 x nv) from data.oMi
void joint_columns(const Kernel & K, const Data & d, Eigen::Matrix<double, 6, Eigen::Dynamic> & oS)
{
  const Model & m = K.model;
  for (int j = 1; j < m.njoints; ++j)
  {
    const int iv = m.idx_vs[j];
    if (K.nvj[j] == 6)
    {
      for (int c = 0; c < 6; ++c)
      {
        Motion::Vector6 e = Motion::Vector6::Zero();
        e[c] = 1.0;
        oS.col(iv + c) = d.oMi[j].act(Motion(e)).toVector();
      }
    }
    else
    {
      for (int c = 0; c < 3; ++c)
      {
        Motion::Vector6 e = Motion::Vector6::Zero();
        e[3 + c] = 1.0;
        oS.col(iv + c) = d.oMi[j].act(Motion(e)).toVector();
      }
    }
  }
}

}  // namespace

extern "C" {

const char * biodyn_kernel_hash() { return BIODYN_KERNEL_HASH; }

// types[j-1]: 0 = free-flyer, 1 = spherical. placements (nj-1, 12): R row-major (9) then p (3).
// inertias (nj-1, 13): mass, lever (3), rotational inertia about the COM row-major (9). gravity (3).
void * biodyn_model_new(int nj, const int * parents, const int * types, const double * placements,
                        const double * inertias, const double * gravity, const double * armature)
{
  std::unique_ptr<Kernel> K(new Kernel());
  Model & m = K->model;
  K->nvj.assign(nj + 1, 0);
  for (int i = 0; i < nj; ++i)
  {
    const double * P = placements + 12 * i;
    Eigen::Matrix3d R;
    R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
    const SE3 M(R, Eigen::Vector3d(P[9], P[10], P[11]));
    const std::string name = "j" + std::to_string(i + 1);
    pinocchio::JointIndex id;
    if (types[i] == 0)
      id = m.addJoint((pinocchio::JointIndex)parents[i], pinocchio::JointModelFreeFlyer(), M, name);
    else if (types[i] == 1)
      id = m.addJoint((pinocchio::JointIndex)parents[i], pinocchio::JointModelSpherical(), M, name);
    else
      return nullptr;
    const double * Y = inertias + 13 * i;
    Eigen::Matrix3d I;
    I << Y[4], Y[5], Y[6], Y[7], Y[8], Y[9], Y[10], Y[11], Y[12];
    m.appendBodyToJoint(id, Inertia(Y[0], Eigen::Vector3d(Y[1], Y[2], Y[3]), I), SE3::Identity());
    K->nvj[id] = types[i] == 0 ? 6 : 3;
  }
  m.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
  m.gravity.angular().setZero();
  m.armature = CVec(armature, m.nv);
  return K.release();
}

void biodyn_model_free(void * k) { delete static_cast<Kernel *>(k); }

int biodyn_model_nq(void * k) { return static_cast<Kernel *>(k)->model.nq; }
int biodyn_model_nv(void * k) { return static_cast<Kernel *>(k)->model.nv; }

// plain rnea over n frames (q (n, nq), v, a, tau (n, nv)), to check the model transfer
void biodyn_rnea(void * k, int n, const double * q, const double * v, const double * a, double * tau)
{
  const Model & m = static_cast<Kernel *>(k)->model;
  Data d(m);
  for (int f = 0; f < n; ++f)
  {
    pinocchio::rnea(m, d, CVec(q + (size_t)f * m.nq, m.nq), CVec(v + (size_t)f * m.nv, m.nv),
                    CVec(a + (size_t)f * m.nv, m.nv));
    Eigen::Map<Eigen::VectorXd>(tau + (size_t)f * m.nv, m.nv) = d.tau;
  }
}

// Optimal accelerations + ID over n frames. Row-major (C order) arrays:
//   q (n, nq); v, a, sigma2 (n, nv); cov (n, 6, 6); load_joint (L); f_O (L, n, 6) world spatial forces at the
//   world origin [F; M_O].
// Outputs: a_opt, tau (n, nv); r_before (n, 6); R0 (n, 3, 3); moments (n, nj, 3) joint moments in ground.
// Returns 0, or 1 + the first frame whose 6x6 system is not positive definite.
int biodyn_optimal_id(void * k, int n, const double * q, const double * v, const double * a, int L,
                      const int * load_joint, const double * fO, const double * sigma2, const double * cov,
                      double * a_opt, double * tau, double * r_before, double * R0, double * moments,
                      int num_threads)
{
  const Kernel & K = *static_cast<Kernel *>(k);
  const Model & m = K.model;
  const int nv = m.nv, nq = m.nq, nj = m.njoints;
  int bad = n;
#ifdef _OPENMP
#pragma omp parallel num_threads(num_threads > 0 ? num_threads : 1) reduction(min : bad)
#endif
  {
    Data d(m);
    Eigen::Matrix<double, 6, Eigen::Dynamic> oS(6, nv), B(6, nv), BD(6, nv);
    std::vector<Inertia> oY(nj);
    std::vector<Inertia> oYc(nj);
    std::vector<Motion> oa(nj);
    std::vector<Force> of(nj);
    Eigen::VectorXd t(nv), da(nv);
#ifdef _OPENMP
#pragma omp for schedule(static)
#endif
    for (int f = 0; f < n; ++f)
    {
      const size_t fv = (size_t)f * nv;
      pinocchio::rnea(m, d, CVec(q + (size_t)f * nq, nq), CVec(v + fv, nv), CVec(a + fv, nv));
      t = d.tau;
      d.oMi[0].setIdentity();
      for (int j = 1; j < nj; ++j)
        d.oMi[j] = d.oMi[m.parents[j]] * d.liMi[j];
      // external loads: tau_s -= S_s^T (oMs^-1 f) along the support path of the loaded joint
      for (int l = 0; l < L; ++l)
      {
        const double * g = fO + ((size_t)l * n + f) * 6;
        const Force fw(Eigen::Vector3d(g[0], g[1], g[2]), Eigen::Vector3d(g[3], g[4], g[5]));
        for (int s = load_joint[l]; s > 0; s = (int)m.parents[s])
        {
          const Force fl = d.oMi[s].actInv(fw);
          const int iv = m.idx_vs[s];
          if (K.nvj[s] == 6)
            t.segment<6>(iv) -= fl.toVector();
          else
            t.segment<3>(iv) -= fl.angular();
        }
      }
      Eigen::Map<Eigen::Matrix<double, 6, 1>>(r_before + (size_t)f * 6) = t.head<6>();
      // composite inertias in the world frame and the base rows of M
      for (int j = 1; j < nj; ++j)
        oYc[j] = oY[j] = d.oMi[j].act(m.inertias[j]);
      for (int j = nj - 1; j > 1; --j)
        oYc[m.parents[j]] += oYc[j];
      joint_columns(K, d, oS);
      for (int j = 1; j < nj; ++j)
      {
        const int iv = m.idx_vs[j];
        for (int c = 0; c < K.nvj[j]; ++c)
        {
          const Force fj = oYc[j] * Motion(Motion::Vector6(oS.col(iv + c)));
          B.col(iv + c) = d.oMi[1].actInv(fj).toVector();
        }
      }
      // 6x6 Woodbury solve
      const CVec D(sigma2 + fv, nv);
      BD = B * D.asDiagonal();
      Eigen::Matrix<double, 6, 6> S =
        Eigen::Map<const Eigen::Matrix<double, 6, 6, Eigen::RowMajor>>(cov + (size_t)f * 36);
      S.noalias() += BD * B.transpose();
      Eigen::LLT<Eigen::Matrix<double, 6, 6>> llt(S);
      if (llt.info() != Eigen::Success)
      {
        bad = f < bad ? f : bad;
        continue;
      }
      const Eigen::Matrix<double, 6, 1> mu = llt.solve(t.head<6>());
      da.noalias() = -BD.transpose() * mu;
      Eigen::Map<Eigen::VectorXd>(a_opt + fv, nv) = CVec(a + fv, nv) + da;
      // tau* = tau_s + M da: world-frame pass with zero velocity and no gravity
      oa[0].setZero();
      for (int j = 1; j < nj; ++j)
      {
        const int iv = m.idx_vs[j];
        Motion::Vector6 acc = oa[m.parents[j]].toVector();
        acc.noalias() += oS.middleCols(iv, K.nvj[j]) * da.segment(iv, K.nvj[j]);
        oa[j] = Motion(acc);
        of[j] = oY[j] * oa[j];
      }
      for (int j = nj - 1; j > 1; --j)
        of[m.parents[j]] += of[j];
      for (int j = 1; j < nj; ++j)
      {
        const int iv = m.idx_vs[j];
        t.segment(iv, K.nvj[j]).noalias() += oS.middleCols(iv, K.nvj[j]).transpose() * of[j].toVector();
      }
      t.noalias() += m.armature.cwiseProduct(da);
      Eigen::Map<Eigen::VectorXd>(tau + fv, nv) = t;
      Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R0 + (size_t)f * 9) = d.oMi[1].rotation();
      double * mo = moments + (size_t)f * (nj - 1) * 3;
      for (int j = 1; j < nj; ++j)
      {
        const int iv = m.idx_vs[j];
        Eigen::Map<Eigen::Vector3d>(mo + 3 * (j - 1)) =
          d.oMi[j].rotation() * t.segment<3>(K.nvj[j] == 6 ? iv + 3 : iv);
      }
    }
  }
  return bad < n ? bad + 1 : 0;
}

}  // extern "C"
