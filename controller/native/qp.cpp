// placeholder: implemented on its own branch
#include "qp.hpp"
#include "errors.hpp"
namespace wbc {
struct TaskOrientedQp::Impl { QpTermsSpec terms; };
TaskOrientedQp::TaskOrientedQp(const std::vector<Task>&, const std::vector<PlaneContact>&, const Eigen::VectorXd&, const Eigen::VectorXd&, const std::string&, const std::string&, double, int, const std::vector<int>&) : impl_(std::make_unique<Impl>()) {}
TaskOrientedQp::~TaskOrientedQp() = default;
const QpTermsSpec& TaskOrientedQp::terms_spec() const { return impl_->terms; }
void TaskOrientedQp::set_weights(const std::vector<double>&, double) {}
void TaskOrientedQp::set_torque_limits(const Eigen::VectorXd&, const Eigen::VectorXd&) {}
void TaskOrientedQp::prepare(const SnapshotPtr&) { throw Error("native QP: not built yet"); }
void TaskOrientedQp::reset() {}
QpProblem TaskOrientedQp::problem() const { return {}; }
int TaskOrientedQp::n_var() const { return 0; }
int TaskOrientedQp::n_eq() const { return 0; }
int TaskOrientedQp::n_in() const { return 0; }
int TaskOrientedQp::retries() const { return 0; }
double TaskOrientedQp::cost_scale() const { return 1.0; }
}
