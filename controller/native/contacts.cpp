// controller/wbc/contacts.py: the rows of eq. 15, the grasp map of eq. 14, the contact cost's weights.
#include "contacts.hpp"

#include <pinocchio/spatial/skew.hpp>

#include <algorithm>
#include <cmath>

#include "errors.hpp"

namespace wbc {

std::vector<PlaneContact> PlaneContact::from_specs(const std::vector<ContactSpec>& specs) {
  std::vector<PlaneContact> contacts;
  for (const ContactSpec& c : specs) contacts.push_back(from_spec(c));
  return contacts;
}

PlaneContact PlaneContact::from_spec(const ContactSpec& spec) {
  PlaneContact c;
  c.name = spec.name;
  if (spec.frame_id < 0) throw Error("contact '" + spec.name + "': no frame id");
  c.frame_id = static_cast<pinocchio::FrameIndex>(spec.frame_id);
  c.mu = spec.mu;
  c.fz_max = spec.fz_max;
  c.cop_x_min = spec.cop_x_min;
  c.cop_x_max = spec.cop_x_max;
  c.cop_y_min = spec.cop_y_min;
  c.cop_y_max = spec.cop_y_max;
  return c;
}

void PlaneContact::rows(Eigen::Ref<Eigen::Matrix<double, kRowsPerContact, 6>> c,
                        Eigen::Ref<Eigen::Matrix<double, kRowsPerContact, 1>> d) const {
  const double m2 = mu / std::sqrt(2.0);
  c.setZero();
  c(0, 2) = 1.0;                              // f_z ≤ ε
  c(1, 0) = 1.0, c(1, 2) = m2;                // f_x + μ/√2 f_z ≤ 0
  c(2, 0) = -1.0, c(2, 2) = m2;               // −f_x + μ/√2 f_z ≤ 0
  c(3, 1) = 1.0, c(3, 2) = m2;                // f_y ...
  c(4, 1) = -1.0, c(4, 2) = m2;
  c(5, 2) = mu, c(5, 5) = 1.0;                // m_z + μ f_z ≤ 0
  c(6, 2) = mu, c(6, 5) = -1.0;               // −m_z + μ f_z ≤ 0
  c(7, 2) = -cop_x_min, c(7, 4) = -1.0;       // CoP x = −m_y / f_z ≥ x_min
  c(8, 2) = cop_x_max, c(8, 4) = 1.0;         //          ≤ x_max
  c(9, 2) = -cop_y_min, c(9, 3) = 1.0;        // CoP y = m_x / f_z ≥ y_min
  c(10, 2) = cop_y_max, c(10, 3) = -1.0;      //          ≤ y_max
  d.setZero();
  d(0) = fz_max;
}

void stacked_rows(const std::vector<PlaneContact>& contacts, Eigen::MatrixXd& c, Eigen::VectorXd& d) {
  const auto n = static_cast<Eigen::Index>(contacts.size());
  c.setZero(kRowsPerContact * n, 6 * n);
  d.setZero(kRowsPerContact * n);
  for (Eigen::Index j = 0; j < n; ++j)
    contacts[static_cast<std::size_t>(j)].rows(c.block<kRowsPerContact, 6>(kRowsPerContact * j, 6 * j),
                                               d.segment<kRowsPerContact>(kRowsPerContact * j));
}

void grasp_map(const std::vector<pinocchio::SE3>& placements, Eigen::Ref<Eigen::MatrixXd> g) {
  g.setZero();
  for (std::size_t j = 0; j < placements.size(); ++j) {
    const auto col = static_cast<Eigen::Index>(6 * j);
    const Eigen::Matrix3d& r = placements[j].rotation();
    g.block<3, 3>(0, col) = r;
    g.block<3, 3>(3, col).noalias() = pinocchio::skew(placements[j].translation()) * r;
    g.block<3, 3>(3, col + 3) = r;
  }
}

Eigen::VectorXd wrench_cost_weights(const std::vector<PlaneContact>& contacts, const std::string& scale) {
  if (scale != "uniform" && scale != "bounds")
    throw std::invalid_argument("unknown wrench scale '" + scale + "'; allowed: uniform, bounds");
  const auto n = static_cast<Eigen::Index>(contacts.size());
  Eigen::VectorXd w(6 * n);
  for (Eigen::Index j = 0; j < n; ++j) w.segment<6>(6 * j) << 1.0, 1.0, 0.0, 1.0, 1.0, 1.0;
  if (scale == "uniform" || n == 0) return w;
  Eigen::MatrixXd bounds(n, 6);  // per contact: the bound on each component relative to |f_z|
  for (Eigen::Index j = 0; j < n; ++j) {
    const PlaneContact& c = contacts[static_cast<std::size_t>(j)];
    const double y = std::max(std::abs(c.cop_y_min), std::abs(c.cop_y_max));
    const double x = std::max(std::abs(c.cop_x_min), std::abs(c.cop_x_max));
    bounds.row(j) << c.mu, c.mu, 1.0, y, x, c.mu;
  }
  const Eigen::RowVectorXd widest = bounds.colwise().maxCoeff();
  for (Eigen::Index j = 0; j < n; ++j)
    for (int i = 0; i < 6; ++i) {
      const double ratio = widest(i) / bounds(j, i);
      w(6 * j + i) *= ratio * ratio;
    }
  return w;
}

}  // namespace wbc
