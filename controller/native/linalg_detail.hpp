// What linalg.cpp, priority.cpp and dynamics.cpp share beyond linalg.hpp: LAPACK's Cholesky semantics (the
// Python reference decides on dpotrf's info) and Python's repr for the messages. Internal to the core.
#pragma once

#include <Eigen/Core>

#include <string>

namespace wbc {
namespace detail {

// LAPACK's dpotrf (upper) in place on a's upper triangle (the strict lower one is not read): A = Rᵀ R. Returns
// 0, or info = j + 1 for the first pivot j that is not positive or is NaN; rows 0 … j − 1 of R are then the
// Cholesky factor of the leading minor of order j (a blocked dpotrf gives them too, up to rounding).
int cholesky_upper(Eigen::Ref<Eigen::MatrixXd> a);

// dpotrs(R, I): (Rᵀ R)⁻¹ into out (d × d) from the upper-triangular R.
void cholesky_inverse(const Eigen::Ref<const Eigen::MatrixXd>& r, Eigen::Ref<Eigen::MatrixXd> out);

// a's strict lower triangle := its upper one, transposed (a symmetric matrix computed by its upper triangle).
void mirror_upper(Eigen::Ref<Eigen::MatrixXd> a);

// Python's repr() of a str: 'name' (\"it's\" when it holds a single quote), for {name!r} in messages.
std::string py_repr(const std::string& s);

}  // namespace detail
}  // namespace wbc
