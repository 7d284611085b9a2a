// placeholder: implemented on its own branch
#include "step.hpp"
#include "errors.hpp"
namespace wbc {
RtController::RtController(const pinocchio::Model& model, const ControllerSpec& spec) : model_(model), settings_(spec.settings), kin_(model), stack_({}) {}
RtController::~RtController() = default;
void RtController::set_weights(const std::vector<double>&, double) {}
void RtController::set_torque_limit(const Eigen::VectorXd&) {}
void RtController::measure(const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>&) {}
void RtController::hold_targets(const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::Ref<Eigen::VectorXd>) {}
void RtController::prepare(const SnapshotPtr&) {}
StepInfo RtController::step(const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>&, const SnapshotPtr&, bool, Eigen::Ref<Eigen::VectorXd>) { throw Error("native RT step: not built yet"); }
void RtController::reset() {}
}
