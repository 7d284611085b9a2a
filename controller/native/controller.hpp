// The native core's face to Python (controller._native): a Robot for model checks and the Controller, the
// paper's two sides on one immutable model — the non-RT snapshot (dynamics.hpp) and the RT step (step.hpp) —
// each on its own workspace and lock, so that two threads may run them at once. Eigen and the standard
// library only: the binding includes this and nothing of Pinocchio or proxsuite.
#pragma once

#include <Eigen/Core>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "outputs.hpp"
#include "snapshot.hpp"
#include "spec.hpp"

namespace wbc {

class RtController;  // step.hpp

// The model alone, with the algorithms the Python side uses, for comparing the two models (tests).
class Robot {
 public:
  explicit Robot(const ModelSpec& spec);
  ~Robot();
  int nq() const;
  int nv() const;
  int njoints() const;
  int nframes() const;
  std::vector<std::string> frame_names() const;
  std::vector<int> frame_parent_joints() const;
  Eigen::VectorXd body_masses() const;          // per joint, the universe first [kg]
  Eigen::MatrixXd body_inertias() const;        // (njoints, 10): mass, lever (3), inertia about the CoM (6)
  Eigen::MatrixXd crba(const Eigen::Ref<const Eigen::VectorXd>& q);  // A, symmetric
  Eigen::VectorXd rnea(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                       const Eigen::Ref<const Eigen::VectorXd>& a);
  Eigen::MatrixXd minverse(const Eigen::Ref<const Eigen::VectorXd>& q);  // A⁻¹, symmetric
  // After the joint Jacobians at q: a frame's Jacobian (LOCAL_WORLD_ALIGNED, or LOCAL), its 4 × 4 placement,
  // the CoM and its Jacobian.
  Eigen::MatrixXd frame_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, int frame, bool local);
  Eigen::Matrix4d frame_placement(const Eigen::Ref<const Eigen::VectorXd>& q, int frame);
  Eigen::MatrixXd com_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q);
  Eigen::Vector3d com(const Eigen::Ref<const Eigen::VectorXd>& q);

  // tasks.hpp's TaskStack on this model at (q, v) and flat targets: error, ẋ, J̇ q̇, reference (Σd each),
  // the measured values (the targets' value slots) and J (Σd × nv).
  struct TaskEvaluation {
    Eigen::VectorXd error, velocity, drift, reference, values;
    Eigen::MatrixXd jacobian;
  };
  TaskEvaluation evaluate_tasks(const std::vector<TaskSpec>& tasks, const Eigen::Ref<const Eigen::VectorXd>& q,
                                const Eigen::Ref<const Eigen::VectorXd>& v,
                                const Eigen::Ref<const Eigen::VectorXd>& targets);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

class Controller {
 public:
  explicit Controller(const ControllerSpec& spec);
  ~Controller();
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  // ---- sizes
  int nq() const;
  int nv() const;
  int task_rows() const;    // Σd
  int target_size() const;  // entries of a flat target vector (tasks.hpp's TargetLayout)
  int step_size() const;    // entries of a step's output buffer (step.hpp's StepLayout)
  std::vector<int> target_offsets() const;  // per task: values, velocity, acceleration, force (4 m entries)
  std::vector<int> step_offsets() const;    // torque, torque_raw, reference, xdd_opt, amendment, errors,
                                            // contact_wrench, contact_margin, size

  // ---- non-RT side (its own kinematics and lock)
  SnapshotPtr snapshot(const Eigen::Ref<const Eigen::VectorXd>& q, long tick, const std::string& resolution);
  // The same snapshot on the controller's own non-RT thread (nonrt_thread.hpp): begin returns at once,
  // end waits for it (and rethrows its error).
  void snapshot_begin(const Eigen::Ref<const Eigen::VectorXd>& q, long tick, const std::string& resolution);
  SnapshotPtr snapshot_end();
  // A snapshot computed elsewhere (the Python reference, a worker process), with its QP terms added here.
  SnapshotPtr adopt(DynamicsSnapshot snap) const;

  // ---- RT side (its own kinematics and lock)
  void prepare(const SnapshotPtr& snap);
  StepInfo step(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                const Eigen::Ref<const Eigen::VectorXd>& targets, const SnapshotPtr& snap, bool measured,
                Eigen::Ref<Eigen::VectorXd> out);
  void measure(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);
  void hold_targets(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                    Eigen::Ref<Eigen::VectorXd> targets);
  void renew();  // the next step solves on a fresh QP solver (WholeBodyController.renew_solver)
  void reset();  // the QP's warm start and the last applied torque (WholeBodyController.reset_solvers)
  void set_weights(const std::vector<double>& task_weights, double contact_weight);
  void set_torque_limit(const Eigen::Ref<const Eigen::VectorXd>& limit);
  void set_gains(int task, double kp, double kv);  // NaN keeps a gain
  // The comparison methods (section V): "proposed", "qp" or "hqp" from the next step on (step.hpp).
  void set_method(const std::string& name);
  void set_baseline_weights(const std::vector<double>& task_weights, double contact_weight);
  int hqp_levels() const;                    // the HQP's priority levels + its last level (0: no baselines)
  Eigen::VectorXd hqp_level_z(int level) const;  // a level's inequality multipliers after its last good solve

  // ---- RT readouts, after step or measure
  Eigen::Vector3d com() const;
  Eigen::Vector3d com_velocity() const;
  Eigen::VectorXd task_values() const;  // measured part values, as in a target's value slots
  Eigen::VectorXd h() const;            // b + g
  Eigen::Matrix4d placement(int frame) const;
  QpProblem qp_problem() const;
  Eigen::VectorXd qp_rho() const;  // the decision variables of the last solve (the last good ρ on a failure)
  int qp_n_var() const;
  int qp_retries() const;
  int qp_joint_relaxations() const;
  double qp_cost_scale() const;

  // ---- the RT side for the library's own readers after a tick (state_encoder.cpp), locked while in view
  struct RtView {
    std::unique_lock<std::mutex> lock;
    const RtController& rt;
  };
  RtView rt_view() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace wbc
