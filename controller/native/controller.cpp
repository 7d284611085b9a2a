// controller.hpp: the Robot and the Controller facade over the model, the non-RT snapshot and the RT step.
#include "controller.hpp"

#include "nonrt_thread.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <mutex>

#include "dynamics.hpp"
#include "errors.hpp"
#include "model.hpp"
#include "qp_terms.hpp"
#include "step.hpp"
#include "tasks.hpp"

namespace wbc {

using ConstRef = Eigen::Ref<const Eigen::VectorXd>;

// ------------------------------------------------------------------------------------------------ Robot

struct Robot::Impl {
  pinocchio::Model model;
  pinocchio::Data data;
  std::mutex mutex;
  explicit Impl(const ModelSpec& spec) : model(build_model(spec)), data(model) {}
  void check(const ConstRef& q) const {
    if (q.size() != model.nq)
      throw Error("q has " + std::to_string(q.size()) + " entries; the model has nq = " + std::to_string(model.nq));
  }
  pinocchio::FrameIndex frame(int id) const {
    if (id < 0 || id >= static_cast<int>(model.nframes)) throw Error("no frame " + std::to_string(id));
    return static_cast<pinocchio::FrameIndex>(id);
  }
};

Robot::Robot(const ModelSpec& spec) : impl_(std::make_unique<Impl>(spec)) {}
Robot::~Robot() = default;
int Robot::nq() const { return impl_->model.nq; }
int Robot::nv() const { return impl_->model.nv; }
int Robot::njoints() const { return impl_->model.njoints; }
int Robot::nframes() const { return static_cast<int>(impl_->model.nframes); }

std::vector<std::string> Robot::frame_names() const {
  std::vector<std::string> names;
  for (const auto& f : impl_->model.frames) names.push_back(f.name);
  return names;
}

std::vector<int> Robot::frame_parent_joints() const {
  std::vector<int> joints;
  for (const auto& f : impl_->model.frames) joints.push_back(static_cast<int>(f.parentJoint));
  return joints;
}

Eigen::VectorXd Robot::body_masses() const {
  const auto& inertias = impl_->model.inertias;
  Eigen::VectorXd out(static_cast<Eigen::Index>(inertias.size()));
  for (std::size_t i = 0; i < inertias.size(); ++i) out[static_cast<Eigen::Index>(i)] = inertias[i].mass();
  return out;
}

Eigen::MatrixXd Robot::body_inertias() const {
  const auto& inertias = impl_->model.inertias;
  Eigen::MatrixXd out(static_cast<Eigen::Index>(inertias.size()), 10);
  for (std::size_t i = 0; i < inertias.size(); ++i) {
    const auto row = static_cast<Eigen::Index>(i);
    out(row, 0) = inertias[i].mass();
    out.block<1, 3>(row, 1) = inertias[i].lever().transpose();
    out.block<1, 6>(row, 4) = inertias[i].inertia().data().transpose();
  }
  return out;
}

Eigen::MatrixXd Robot::crba(const ConstRef& q) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  pinocchio::crba(impl_->model, impl_->data, q);
  return impl_->data.M.selfadjointView<Eigen::Upper>();
}

Eigen::VectorXd Robot::rnea(const ConstRef& q, const ConstRef& v, const ConstRef& a) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  return pinocchio::rnea(impl_->model, impl_->data, q, v, a);
}

Eigen::MatrixXd Robot::minverse(const ConstRef& q) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  pinocchio::computeMinverse(impl_->model, impl_->data, q);
  return impl_->data.Minv.selfadjointView<Eigen::Upper>();
}

Eigen::MatrixXd Robot::frame_jacobian(const ConstRef& q, int frame, bool local) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  const auto id = impl_->frame(frame);
  pinocchio::computeJointJacobians(impl_->model, impl_->data, q);
  pinocchio::updateFramePlacements(impl_->model, impl_->data);
  Matrix6x j = Matrix6x::Zero(6, impl_->model.nv);
  pinocchio::getFrameJacobian(impl_->model, impl_->data, id, local ? pinocchio::LOCAL : pinocchio::LOCAL_WORLD_ALIGNED, j);
  return j;
}

Eigen::Matrix4d Robot::frame_placement(const ConstRef& q, int frame) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  const auto id = impl_->frame(frame);
  pinocchio::framesForwardKinematics(impl_->model, impl_->data, q);
  return impl_->data.oMf[id].toHomogeneousMatrix();
}

Eigen::MatrixXd Robot::com_jacobian(const ConstRef& q) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  return pinocchio::jacobianCenterOfMass(impl_->model, impl_->data, q, false);
}

Eigen::Vector3d Robot::com(const ConstRef& q) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  return pinocchio::centerOfMass(impl_->model, impl_->data, q, false);
}

Robot::TaskEvaluation Robot::evaluate_tasks(const std::vector<TaskSpec>& specs, const ConstRef& q, const ConstRef& v,
                                            const ConstRef& targets) {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->check(q);
  std::vector<Task> tasks;
  for (const TaskSpec& spec : specs) tasks.push_back(Task::from_spec(spec, impl_->model.nv));
  TaskStack stack(std::move(tasks));
  Kinematics kin(impl_->model);
  kin.update_motion(q, v);
  stack.evaluate(kin, targets);
  TaskEvaluation out{stack.error(), stack.velocity(), stack.drift(), stack.reference(), stack.values(),
                     Eigen::MatrixXd::Zero(stack.rows(), impl_->model.nv)};
  kin.update_dynamics(q);
  stack.jacobian(kin, out.jacobian);
  return out;
}

// ------------------------------------------------------------------------------------------- Controller

struct Controller::Impl {
  const pinocchio::Model model;  // read by both sides, never written
  ControllerSpec spec;
  RtController rt;
  std::mutex rt_mutex;
  // the non-RT side: its own kinematics and stack (their scratch), the contacts and the QP terms' inputs
  Kinematics nonrt_kin;
  TaskStack nonrt_stack;
  std::vector<PlaneContact> contacts;
  QpTermsSpec terms;
  std::mutex nonrt_mutex;
  // declared last, so destroyed first: its job reads the members above
  NonRtThread nonrt_thread;

  explicit Impl(const ControllerSpec& s)
      : model(build_model(s.model)),
        spec(s),
        rt(model, spec),
        nonrt_kin(model),
        nonrt_stack(Task::from_specs(spec.tasks, model.nv)),
        contacts(PlaneContact::from_specs(spec.contacts)),
        terms(qp_terms_spec(nonrt_stack.tasks(), contacts, spec.settings.wrench_scale)) {}
  void check_state(const ConstRef& q, const ConstRef& v) const {
    if (q.size() != model.nq || v.size() != model.nv)
      throw Error("the state has nq = " + std::to_string(q.size()) + ", nv = " + std::to_string(v.size()) +
                  "; the model has nq = " + std::to_string(model.nq) + ", nv = " + std::to_string(model.nv));
  }
};

Controller::Controller(const ControllerSpec& spec) : impl_(std::make_unique<Impl>(spec)) {}
Controller::~Controller() = default;

int Controller::nq() const { return impl_->model.nq; }
int Controller::nv() const { return impl_->model.nv; }
int Controller::task_rows() const { return impl_->rt.stack().rows(); }
int Controller::target_size() const { return impl_->rt.stack().target_layout().size; }
int Controller::step_size() const { return impl_->rt.layout().size; }

std::vector<int> Controller::target_offsets() const {
  const TargetLayout& t = impl_->rt.stack().target_layout();
  std::vector<int> out;
  for (std::size_t i = 0; i < t.values.size(); ++i)
    out.insert(out.end(), {t.values[i], t.velocity[i], t.acceleration[i], t.force[i]});
  return out;
}

std::vector<int> Controller::step_offsets() const {
  const StepLayout& l = impl_->rt.layout();
  return {l.torque, l.torque_raw, l.reference, l.xdd_opt, l.amendment, l.errors, l.contact_wrench, l.contact_margin,
          l.size};
}

SnapshotPtr Controller::snapshot(const ConstRef& q, long tick, const std::string& resolution) {
  std::lock_guard<std::mutex> lock(impl_->nonrt_mutex);
  if (q.size() != impl_->model.nq) throw Error("q has " + std::to_string(q.size()) + " entries; nq = " + std::to_string(impl_->model.nq));
  const std::string& how = resolution.empty() ? impl_->spec.settings.resolution : resolution;
  return compute_snapshot(impl_->nonrt_kin, impl_->nonrt_stack, impl_->contacts, q, tick,
                          impl_->spec.settings.decomposition, how, impl_->terms);
}

void Controller::snapshot_begin(const ConstRef& q, long tick, const std::string& resolution) {
  if (q.size() != impl_->model.nq) throw Error("q has " + std::to_string(q.size()) + " entries; nq = " + std::to_string(impl_->model.nq));
  Eigen::VectorXd at = q;  // the job's own copy: the caller's array may change before the job runs
  impl_->nonrt_thread.post([this, at = std::move(at), tick, resolution] { return snapshot(at, tick, resolution); });
}

SnapshotPtr Controller::snapshot_end() { return impl_->nonrt_thread.wait(); }

SnapshotPtr Controller::adopt(DynamicsSnapshot snap) const {
  const Eigen::Index k = impl_->model.nv - 6;
  const Eigen::Index c = 6 * static_cast<Eigen::Index>(impl_->contacts.size());
  const Eigen::Index rows = impl_->rt.stack().rows();
  if (snap.t_tasks.rows() != k || snap.t_tasks.cols() != rows || snap.t_w.rows() != k || snap.t_w.cols() != c ||
      snap.jbar_c_t_s.rows() != c || snap.jbar_c_t_s.cols() != k || snap.j_phi.rows() != rows ||
      snap.j_phi.cols() != impl_->model.nv || snap.jbar_c_t.rows() != c || snap.lambda_c.rows() != c ||
      snap.j_jbar_c.rows() != rows || snap.j_jbar_c.cols() != c || snap.grasp.cols() != c)
    throw Error("the snapshot's matrices do not fit this controller's tasks and contacts");
  snap.task_bounds = impl_->rt.stack().bounds();
  compute_qp_terms(snap, impl_->terms, snap.qp_terms);
  snap.has_qp_terms = true;
  return std::make_shared<const DynamicsSnapshot>(std::move(snap));
}

void Controller::prepare(const SnapshotPtr& snap) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.prepare(snap);
}

StepInfo Controller::step(const ConstRef& q, const ConstRef& v, const ConstRef& targets, const SnapshotPtr& snap,
                          bool measured, Eigen::Ref<Eigen::VectorXd> out) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->check_state(q, v);
  if (out.size() != impl_->rt.layout().size)
    throw Error("the step's output buffer needs " + std::to_string(impl_->rt.layout().size) + " entries");
  return impl_->rt.step(q, v, targets, snap, measured, out);
}

void Controller::measure(const ConstRef& q, const ConstRef& v) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->check_state(q, v);
  impl_->rt.measure(q, v);
}

void Controller::hold_targets(const ConstRef& q, const ConstRef& v, Eigen::Ref<Eigen::VectorXd> targets) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->check_state(q, v);
  impl_->rt.hold_targets(q, v, targets);
}

void Controller::renew() {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.renew();
}

void Controller::reset() {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.reset();
}

void Controller::set_weights(const std::vector<double>& task_weights, double contact_weight) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.set_weights(task_weights, contact_weight);
}

void Controller::set_torque_limit(const ConstRef& limit) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  if (limit.size() != impl_->model.nv - 6) throw Error("torque limits need k = " + std::to_string(impl_->model.nv - 6) + " entries");
  impl_->rt.set_torque_limit(limit);
}

void Controller::set_gains(int task, double kp, double kv) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.set_gains(task, kp, kv);
}

void Controller::set_method(const std::string& name) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.set_method(name);
}

void Controller::set_baseline_weights(const std::vector<double>& task_weights, double contact_weight) {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  impl_->rt.set_baseline_weights(task_weights, contact_weight);
}

int Controller::hqp_levels() const {
  const HierarchicalQp* hqp = impl_->rt.hqp();
  return hqp == nullptr ? 0 : hqp->levels();
}

Eigen::VectorXd Controller::hqp_level_z(int level) const {
  std::lock_guard<std::mutex> lock(impl_->rt_mutex);
  const HierarchicalQp* hqp = impl_->rt.hqp();
  if (hqp == nullptr) throw Error("this controller has no HQP (its tasks do not allow the baselines)");
  return hqp->level_z(level);
}

Eigen::Vector3d Controller::com() const { return impl_->rt.kinematics().com(); }
Eigen::Vector3d Controller::com_velocity() const { return impl_->rt.kinematics().com_velocity(); }
Eigen::VectorXd Controller::task_values() const { return impl_->rt.stack().values(); }
Eigen::VectorXd Controller::h() const { return impl_->rt.kinematics().h(); }

Eigen::Matrix4d Controller::placement(int frame) const {
  if (frame < 0 || frame >= static_cast<int>(impl_->model.nframes)) throw Error("no frame " + std::to_string(frame));
  return impl_->rt.kinematics().placement(static_cast<pinocchio::FrameIndex>(frame)).toHomogeneousMatrix();
}

QpProblem Controller::qp_problem() const { return impl_->rt.qp().problem(); }
Eigen::VectorXd Controller::qp_rho() const { return impl_->rt.qp().result().rho; }
int Controller::qp_n_var() const { return impl_->rt.qp().n_var(); }
int Controller::qp_retries() const { return impl_->rt.qp().retries(); }
int Controller::qp_joint_relaxations() const { return impl_->rt.qp().joint_relaxations(); }
double Controller::qp_cost_scale() const { return impl_->rt.qp().cost_scale(); }

Controller::RtView Controller::rt_view() const {
  return RtView{std::unique_lock<std::mutex>(impl_->rt_mutex), impl_->rt};
}

}  // namespace wbc
