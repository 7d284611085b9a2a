// The task-oriented QP's matrices that change with the snapshot but not with the weights
// (controller/wbc/qp_terms.py), and what they need from the task/contact structure.
#pragma once

#include <string>
#include <vector>

#include "contacts.hpp"
#include "snapshot.hpp"
#include "tasks.hpp"

namespace wbc {

// What the QP's weight-independent terms need besides the snapshot (qp_terms.py's arguments).
struct QpTermsSpec {
  std::vector<int> amend;  // indices of the amendable task rows in the stacked task vector
  Eigen::MatrixXd cc;      // C_c (11N × c): the stacked contact rows of eq. 15
  Eigen::VectorXd pf;      // diag(S_fᵀ W S_f) (c,): the contact cost's selection and scaling
};

// qp.py's structure: amendable rows in stacked order, stacked_rows' C, wrench_cost_weights (``scale``).
QpTermsSpec qp_terms_spec(const std::vector<Task>& tasks, const std::vector<PlaneContact>& contacts,
                          const std::string& wrench_scale);

// qp_terms.py: T = [T_i (amendable columns) | T_w], E = J̄_cᵀ Sᵀ T, P E, Eᵀ P E (exactly symmetric), C_c E,
// W T.
void compute_qp_terms(const DynamicsSnapshot& snap, const QpTermsSpec& spec, QpTerms& out);

}  // namespace wbc
