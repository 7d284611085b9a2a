// Plane contacts: the grasp map G (eq. 14) and the inequality rows of eq. 15 (controller/wbc/contacts.py).
//
// F_c = [f_x f_y f_z m_x m_y m_z] is the wrench the robot applies on the environment in the contact frame
// (z into the robot): a pressing contact has f_z < 0, hence f_z ≤ ε < 0. The 11 rows C F ≤ d per contact:
// f_z ≤ ε; ±f_x + (μ/√2) f_z ≤ 0, ±f_y + (μ/√2) f_z ≤ 0; ±m_z + μ f_z ≤ 0; the CoP rows multiplied through by f_z.
#pragma once

#include <pinocchio/spatial/se3.hpp>

#include <vector>

#include "spec.hpp"

namespace wbc {

constexpr int kRowsPerContact = 11;

struct PlaneContact {
  std::string name;
  pinocchio::FrameIndex frame_id = 0;
  double mu = 0.5;
  double fz_max = -30.0;  // ε [N]
  double cop_x_min = 0, cop_x_max = 0, cop_y_min = 0, cop_y_max = 0;  // [m]

  static PlaneContact from_spec(const ContactSpec& spec);
  static std::vector<PlaneContact> from_specs(const std::vector<ContactSpec>& specs);  // each by from_spec
  // C (11 × 6) and d (11,) with C F ≤ d ⇔ eq. 15 for this contact.
  void rows(Eigen::Ref<Eigen::Matrix<double, kRowsPerContact, 6>> c,
            Eigen::Ref<Eigen::Matrix<double, kRowsPerContact, 1>> d) const;
};

// Block-diagonal C (11N × 6N) and d (11N,) for all contacts.
void stacked_rows(const std::vector<PlaneContact>& contacts, Eigen::MatrixXd& c, Eigen::VectorXd& d);

// G (6 × 6N) of eq. 14: contact-frame wrenches → the net wrench at the world origin; block j is
// [[R_j, 0], [p̂_j R_j, R_j]].
void grasp_map(const std::vector<pinocchio::SE3>& placements, Eigen::Ref<Eigen::MatrixXd> g);

// Diagonal of S_fᵀ W S_f (6N,), the weights of the contact-wrench cost: "uniform" (W = I, f_z never weighted)
// or "bounds" (each component by (b_ref / b)², b its bound relative to |f_z|).
Eigen::VectorXd wrench_cost_weights(const std::vector<PlaneContact>& contacts, const std::string& scale);

}  // namespace wbc
