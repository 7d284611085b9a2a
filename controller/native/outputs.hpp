// What a tick returns and how it is laid out (Eigen and the standard library only: the binding includes this).
#pragma once

#include <Eigen/Core>

namespace wbc {

// proxsuite's QPSolverOutput, in its order (the binding names them as proxsuite's Python enum does).
enum class QpStatus : int { Solved = 0, MaxIterReached, PrimalInfeasible, SolvedClosestPrimalFeasible, DualInfeasible, NotRun };

// The assembled problem of the last solve, in proxsuite's form (qp.py's QpProblem): tests check it.
struct QpProblem {
  Eigen::MatrixXd h, a, c;
  Eigen::VectorXd g, b, l, u;
};

// Where step.py's StepOutput arrays sit in the flat output buffer of one tick, in this order (k joints, Σd
// task rows, m tasks, c contact DoF, 11 rows per contact).
struct StepLayout {
  int torque = 0, torque_raw = 0, reference = 0, xdd_opt = 0, amendment = 0, errors = 0, contact_wrench = 0,
      contact_margin = 0, size = 0;
  StepLayout(int k, int task_rows, int tasks, int contact_dof) {
    int at = 0;
    torque = at, at += k;
    torque_raw = at, at += k;
    reference = at, at += task_rows;
    xdd_opt = at, at += task_rows;
    amendment = at, at += tasks;
    errors = at, at += task_rows;
    contact_wrench = at, at += contact_dof;
    contact_margin = at, at += contact_dof / 6 * 11;
    size = at;
  }
  StepLayout() = default;
};

struct StepInfo {
  bool qp_ok = false;
  int qp_status = static_cast<int>(QpStatus::NotRun);
  int qp_iterations = 0;
  long snapshot_tick = 0;
  long rt_ns = 0;      // compute time of the tick [ns]
  long shared_ns = 0;  // of it: kinematics, task references and J̇_c q̇, which every method needs [ns]
};

}  // namespace wbc
