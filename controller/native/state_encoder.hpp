// The Zenoh state record of one sample, written in one call (controller/bus/state_record.py, StateEncoder).
//
// The record's layout is PROTOCOL.md's, described by state_record.py's StateLayout; Python derives a StatePlan
// from it once (the byte offset of every field) and the encoder writes straight into the record's bytes:
//   - from the RT side of the controller after its tick: q and q̇ the tick ran at (Pinocchio's order: the
//     record holds MuJoCo's, base quaternion w, x, y, z and base linear velocity in world axes), the CoM,
//     every task's measured value, kp and kv;
//   - from the tick's output buffer (step.hpp's StepLayout): Γ, the errors, ẍ*, ẍ^opt, the amendments, the
//     predicted contact wrenches and the margins of eq. 15; the CoPs of the predicted wrenches;
//   - from the packed targets (tasks.hpp's TargetLayout, the array the step read): every task's x_d;
//   - from MuJoCo's data, when Python says the measured wrenches are due (measure): the contact wrenches as
//     robot/sim.py's Sim.stacked_wrenches gives them, and their CoPs, kept until the next measurement;
//   - from Python, each sample: the float scalars and the integer fields in the plan's order, the last
//     command's id, and, only when they change, the goals (kept here until the next change) and measured
//     wrenches Python read itself.
// Rotations become unit quaternions (w, x, y, z) as MuJoCo's mju_mat2Quat makes them. The record and the
// targets are the caller's arrays, handed once (the binding keeps them alive while the encoder lives).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include "controller.hpp"

namespace wbc {

// Byte offsets of the record's fields (state_record.py's StateLayout); -1: not in the record.
struct StatePlan {
  int itemsize = 0;                 // [bytes] of one record
  std::vector<int> scalars;         // float64 fields handed in each sample, in the order handed
  std::vector<int> ints;            // integer fields handed in each sample, in the order handed
  std::vector<int> int_sizes;       // their widths [bytes]: 8 (int64), 4 (int32) or 1 (uint8)
  int q = -1, v = -1, com = -1, tau = -1;
  // per task, in priority order
  std::vector<int> target, goal, actual, error, ref, opt, amendment, kp, kv;
  // per contact
  std::vector<int> wrench_pred, wrench_meas, cop_pred, cop_meas, margin;
  int last_command_id = -1, id_size = 0;  // NUL-padded bytes
  // per contact, in MuJoCo's model: its site, the site's body and that body's root (measure)
  std::vector<int> sites, bodies, roots;
};

// MuJoCo's data after mj_rnePostConstraint, its arrays row-major (the encoder's measure).
struct ContactData {
  const double* cfrc_ext;     // (nbody, 6) [N·m, N] torque and force on each body, world axes, the torque
                              // about the subtree CoM of the body's root
  const double* subtree_com;  // (nbody, 3) [m]
  const double* site_xpos;    // (nsite, 3) [m]
  const double* site_xmat;    // (nsite, 9) row-major
  Eigen::Index nbody, nsite;
};

// Unit quaternion (w, x, y, z) of a rotation matrix given row-major, with mju_mat2Quat's choice among ±q (w ≥ 0
// when the trace is positive, else the largest of x, y, z taken positive) and its bits.
void mat2quat(const double* rotation, double* quat);
// R(quat) v for a unit quaternion (w, x, y, z), with mju_rotVecQuat's bits.
void rotate(const double* quat, const double* v, double* out);
// CoP (x, y) = (−m_y / f_z, m_x / f_z) [m] of a contact-frame wrench; NaN unless it presses (f_z < −1e-6 N)
// (controller/wbc/contacts.py's cop).
void cop(const double* wrench, double* xy);

class StateEncoder {
 public:
  // Encoding into record (itemsize bytes, 8-byte aligned) from the flat targets (the controller's TargetLayout).
  // Raises wbc::Error for a plan that does not fit the controller's tasks and contacts, a field outside the
  // record or overlapping another, a misaligned one, or arrays of other sizes.
  StateEncoder(const Controller& controller, StatePlan plan, const double* targets, Eigen::Index targets_size,
               std::uint8_t* record, Eigen::Index record_size);

  const StatePlan& plan() const { return plan_; }
  int goal_size() const { return goal_size_; }  // entries of the goals' value slots (as in a target)
  const std::uint8_t* record() const { return record_; }

  struct Sample {
    const double* step;  // the tick's output buffer (StepLayout)
    Eigen::Index step_size;
    const double* measured = nullptr;  // 6 per contact, or null: as measured or handed last
    Eigen::Index measured_size = 0;
    const double* goals = nullptr;  // goal_size() entries, or null: as handed last
    Eigen::Index goals_size = 0;
    const double* scalars;  // plan().scalars.size() entries
    Eigen::Index scalars_size;
    const std::int64_t* ints;  // plan().ints.size() entries
    Eigen::Index ints_size;
    const char* id;  // the last command's id (truncated to id_size)
    std::size_t id_size;
  };
  // Write the record of the controller's last tick. Raises wbc::Error for a sample whose sizes do not fit;
  // nothing is written then.
  void encode(const Sample& sample);
  // MuJoCo's data arrays the measurements read, and the caller's array they are also written into (6 per
  // contact), until bound again. Raises wbc::Error for a site or body outside the arrays, or a wrong out.
  void bind(const ContactData& data, double* out, Eigen::Index out_size);
  // The measured wrenches (6 per contact) the robot applies on the environment at each contact site, in the
  // site's frame, moments about its origin (Sim.stacked_wrenches), from the bound data after
  // mj_rnePostConstraint: kept for the next records and written into the bound out. Raises wbc::Error if
  // nothing is bound.
  void measure();

 private:
  const Controller& controller_;
  StatePlan plan_;
  const double* targets_;
  std::uint8_t* record_;
  int nq_ = 0, nv_ = 0, k_ = 0, contacts_ = 0, step_size_ = 0, goal_size_ = 0;
  Eigen::VectorXd goal_values_;  // the goals as the record holds them (rotations as quaternions)
  Eigen::VectorXd measured_;     // the measured wrenches handed last (6 per contact) and their CoPs (2 each)
  Eigen::VectorXd measured_cop_;
  ContactData data_{};             // bound MuJoCo arrays (null: none)
  double* measured_out_ = nullptr;  // and where the measurements go too
  std::mutex mutex_;

  void check(const Sample& s) const;
};

}  // namespace wbc
