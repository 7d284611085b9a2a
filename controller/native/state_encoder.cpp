// controller/bus/state_record.py's StateEncoder.encode (see state_encoder.hpp): one record per call, written
// field by field at the plan's offsets; nothing allocated per sample.
#include "state_encoder.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <tuple>
#include <utility>

#include "errors.hpp"
#include "step.hpp"

namespace wbc {

void mat2quat(const double* r, double* quat) {
  // Row-major r: r[3 i + j] = R_ij. Of 4w² = 1 + tr R, 4x² = 1 + R00 − R11 − R22, 4y², 4z², the square root is
  // taken of the largest (the trace first, as mju_mat2Quat does), the other three from the off-diagonal sums
  // and differences: 4wx = R21 − R12, 4wy = R02 − R20, 4wz = R10 − R01, 4xy = R01 + R10, 4xz = R02 + R20,
  // 4yz = R12 + R21.
  double w, x, y, z;
  if (r[0] + r[4] + r[8] > 0.0) {
    w = 0.5 * std::sqrt(1.0 + r[0] + r[4] + r[8]);
    x = 0.25 * (r[7] - r[5]) / w;
    y = 0.25 * (r[2] - r[6]) / w;
    z = 0.25 * (r[3] - r[1]) / w;
  } else if (r[0] > r[4] && r[0] > r[8]) {
    x = 0.5 * std::sqrt(1.0 + r[0] - r[4] - r[8]);
    w = 0.25 * (r[7] - r[5]) / x;
    y = 0.25 * (r[1] + r[3]) / x;
    z = 0.25 * (r[2] + r[6]) / x;
  } else if (r[4] > r[8]) {
    y = 0.5 * std::sqrt(1.0 - r[0] + r[4] - r[8]);
    w = 0.25 * (r[2] - r[6]) / y;
    x = 0.25 * (r[1] + r[3]) / y;
    z = 0.25 * (r[5] + r[7]) / y;
  } else {
    z = 0.5 * std::sqrt(1.0 - r[0] - r[4] + r[8]);
    w = 0.25 * (r[3] - r[1]) / z;
    x = 0.25 * (r[2] + r[6]) / z;
    y = 0.25 * (r[5] + r[7]) / z;
  }
  // Normalised only when off by more than 1e-15, by the inverse of ‖q‖ summed pairwise: found to give
  // mju_mat2Quat's bits on rotations and on scaled ones (tests/test_native_state_encoder.py).
  const double norm = std::sqrt((w * w + x * x) + (y * y + z * z));
  if (std::abs(norm - 1.0) > 1e-15) {
    const double inverse = 1.0 / norm;
    w *= inverse, x *= inverse, y *= inverse, z *= inverse;
  }
  quat[0] = w;
  quat[1] = x;
  quat[2] = y;
  quat[3] = z;
}

void rotate(const double* quat, const double* v, double* out) {
  // v' = v + 2 u × t, t = w v + u × v with u = (x, y, z): this order of the operations (t's terms summed left
  // to right) gives mju_rotVecQuat's bits (tests/test_native_state_encoder.py)
  const double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  const double tx = w * v[0] + y * v[2] - z * v[1];
  const double ty = w * v[1] + z * v[0] - x * v[2];
  const double tz = w * v[2] + x * v[1] - y * v[0];
  out[0] = v[0] + 2.0 * (y * tz - z * ty);
  out[1] = v[1] + 2.0 * (z * tx - x * tz);
  out[2] = v[2] + 2.0 * (x * ty - y * tx);
}

void cop(const double* wrench, double* xy) {
  const double fz = wrench[2];
  if (fz >= -1e-6) {  // not pressing: no CoP
    xy[0] = xy[1] = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  xy[0] = -(wrench[4] / fz);
  xy[1] = wrench[3] / fz;
}

namespace {

// A task's part values as a target holds them (3, 9 row-major, k) → as the record holds them (3, 4, k).
void part_values(const Task& task, const double* in, double* out) {
  for (const Part& part : task.parts) {
    if (part.rotational()) {
      mat2quat(in, out);
      out += 4;
    } else {
      std::copy(in, in + part.value_size, out);
      out += part.value_size;
    }
    in += part.value_size;
  }
}

int record_width(const Task& task) {
  int width = 0;
  for (const Part& part : task.parts) width += part.rotational() ? 4 : part.value_size;
  return width;
}

int value_size(const Task& task) {
  int size = 0;
  for (const Part& part : task.parts) size += part.value_size;
  return size;
}

void put(std::uint8_t* record, int offset, const double* x, Eigen::Index n) {
  std::memcpy(record + offset, x, static_cast<std::size_t>(n) * sizeof(double));
}

void put(std::uint8_t* record, int offset, double x) { std::memcpy(record + offset, &x, sizeof(double)); }

double* at(std::uint8_t* record, int offset) { return reinterpret_cast<double*>(record + offset); }

std::string size_error(const char* what, Eigen::Index got, Eigen::Index want) {
  return std::string("state encoder: ") + what + " has " + std::to_string(got) + " entries; the encoder needs " +
         std::to_string(want);
}

// The plan's fields fit the controller (one offset per task and contact), lie inside the record, are aligned
// and do not overlap; raises wbc::Error naming the first that does not.
void check_plan(const StatePlan& plan, const std::vector<Task>& tasks, int nq, int nv, int contacts) {
  const auto m = tasks.size();
  const auto nc = static_cast<std::size_t>(contacts);
  const int k = nv - 6;
  // every field: (offset, bytes, alignment, name)
  std::vector<std::tuple<int, int, int, std::string>> fields;
  auto field = [&](int offset, int bytes, int align, const std::string& name) {
    if (offset < 0) throw Error("state plan: no offset for " + name);
    fields.emplace_back(offset, bytes, align, name);
  };
  auto per = [&](const std::vector<int>& offsets, std::size_t count, const char* what, const char* of) {
    if (offsets.size() != count)
      throw Error(std::string("state plan: ") + std::to_string(offsets.size()) + " offsets of " + what + " for " +
                  std::to_string(count) + " " + of);
  };
  if (plan.ints.size() != plan.int_sizes.size())
    throw Error("state plan: " + std::to_string(plan.ints.size()) + " integer offsets but " +
                std::to_string(plan.int_sizes.size()) + " integer sizes");
  for (std::size_t i = 0; i < plan.scalars.size(); ++i) field(plan.scalars[i], 8, 8, "scalar #" + std::to_string(i));
  for (std::size_t i = 0; i < plan.ints.size(); ++i) {
    const int size = plan.int_sizes[i];
    if (size != 8 && size != 4 && size != 1)
      throw Error("state plan: integer #" + std::to_string(i) + " is " + std::to_string(size) +
                  " bytes wide; integers are 8, 4 or 1 bytes wide");
    field(plan.ints[i], size, size, "integer #" + std::to_string(i));
  }
  field(plan.q, 8 * nq, 8, "q");
  field(plan.v, 8 * nv, 8, "v");
  field(plan.com, 24, 8, "com");
  field(plan.tau, 8 * k, 8, "tau");
  const std::vector<std::pair<const std::vector<int>*, std::string>> per_task = {
      {&plan.target, "target"}, {&plan.goal, "goal"}, {&plan.actual, "actual"},
      {&plan.error, "error"},   {&plan.ref, "ref"},   {&plan.opt, "opt"},
      {&plan.amendment, "amendment"}, {&plan.kp, "kp"}, {&plan.kv, "kv"}};
  for (const auto& [offsets, name] : per_task) {
    per(*offsets, m, name.c_str(), "tasks");
    const bool value = name == "target" || name == "goal" || name == "actual";
    const bool rows = name == "error" || name == "ref" || name == "opt";
    for (std::size_t i = 0; i < m; ++i) {
      const Task& task = tasks[i];
      const int bytes = value ? 8 * record_width(task) : rows ? 8 * task.dim() : 8;
      field((*offsets)[i], bytes, 8, "task '" + task.name + "' " + name);
    }
  }
  const std::vector<std::tuple<const std::vector<int>*, std::string, int>> per_contact = {
      {&plan.wrench_pred, "wrench_pred", 6}, {&plan.wrench_meas, "wrench_meas", 6}, {&plan.cop_pred, "cop_pred", 2},
      {&plan.cop_meas, "cop_meas", 2}, {&plan.margin, "margin", kRowsPerContact}};
  for (const auto& [offsets, name, width] : per_contact) {
    per(*offsets, nc, name.c_str(), "contacts");
    for (std::size_t j = 0; j < nc; ++j)
      field((*offsets)[j], 8 * width, 8, "contact #" + std::to_string(j) + " " + name);
  }
  for (const auto& [indices, name] : {std::pair{&plan.sites, "sites"}, std::pair{&plan.bodies, "bodies"},
                                      std::pair{&plan.roots, "roots"}}) {
    per(*indices, nc, name, "contacts");
    for (int index : *indices)
      if (index < 0) throw Error(std::string("state plan: a negative index among the contacts' ") + name);
  }
  if (plan.id_size < 0) throw Error("state plan: id_size < 0");
  field(plan.last_command_id, plan.id_size, 1, "last_command_id");

  std::sort(fields.begin(), fields.end());
  std::string previous;  // the field that ends last so far
  int end = 0;
  for (const auto& [offset, bytes, align, name] : fields) {
    if (offset % align != 0)
      throw Error("state plan: " + name + " at byte " + std::to_string(offset) + " is not aligned to " +
                  std::to_string(align) + " bytes");
    if (offset + bytes > plan.itemsize)
      throw Error("state plan: " + name + " (bytes " + std::to_string(offset) + "–" + std::to_string(offset + bytes) +
                  ") ends past the record's " + std::to_string(plan.itemsize) + " bytes");
    if (bytes == 0) continue;
    if (offset < end)
      throw Error("state plan: " + name + " at byte " + std::to_string(offset) + " overlaps " + previous +
                  " (which ends at byte " + std::to_string(end) + ")");
    previous = name;
    end = offset + bytes;
  }

}

}  // namespace

StateEncoder::StateEncoder(const Controller& controller, StatePlan plan, const double* targets,
                           Eigen::Index targets_size, std::uint8_t* record, Eigen::Index record_size)
    : controller_(controller), plan_(std::move(plan)), targets_(targets), record_(record) {
  const auto view = controller_.rt_view();
  const RtController& rt = view.rt;
  const std::vector<Task>& tasks = rt.stack().tasks();
  const StepLayout& layout = rt.layout();
  nq_ = controller_.nq();
  nv_ = controller_.nv();
  k_ = nv_ - 6;
  contacts_ = (layout.contact_margin - layout.contact_wrench) / 6;
  step_size_ = layout.size;
  const int target_size = rt.stack().target_layout().size;
  if (targets_size != target_size) throw Error(size_error("the targets", targets_size, target_size));
  if (record_size != plan_.itemsize) throw Error(size_error("the record", record_size, plan_.itemsize));
  if (reinterpret_cast<std::uintptr_t>(record) % alignof(double) != 0)
    throw Error("state encoder: the record's buffer is not aligned to 8 bytes");

  check_plan(plan_, tasks, nq_, nv_, contacts_);

  int goal_width = 0;
  for (const Task& task : tasks) {
    goal_size_ += value_size(task);
    goal_width += record_width(task);
  }
  goal_values_.setConstant(goal_width, std::numeric_limits<double>::quiet_NaN());  // until the first goals
  measured_.setConstant(6 * contacts_, std::numeric_limits<double>::quiet_NaN());
  measured_cop_.setConstant(2 * contacts_, std::numeric_limits<double>::quiet_NaN());
}

void StateEncoder::bind(const ContactData& d, double* out, Eigen::Index out_size) {
  if (out_size != 6 * contacts_) throw Error(size_error("the measured wrenches' output", out_size, 6 * contacts_));
  for (std::size_t j = 0; j < plan_.sites.size(); ++j)
    if (plan_.sites[j] >= d.nsite || plan_.bodies[j] >= d.nbody || plan_.roots[j] >= d.nbody)
      throw Error("state encoder: contact #" + std::to_string(j) + "'s site " + std::to_string(plan_.sites[j]) +
                  " or body " + std::to_string(plan_.bodies[j]) + " is not in MuJoCo's data (" +
                  std::to_string(d.nsite) + " sites, " + std::to_string(d.nbody) + " bodies)");
  std::lock_guard<std::mutex> lock(mutex_);
  data_ = d;
  measured_out_ = out;
}

void StateEncoder::measure() {
  if (data_.cfrc_ext == nullptr) throw Error("state encoder: no MuJoCo data bound to measure from");
  const ContactData& d = data_;
  std::lock_guard<std::mutex> lock(mutex_);
  for (int j = 0; j < contacts_; ++j) {
    const auto jj = static_cast<std::size_t>(j);
    const double* ext = d.cfrc_ext + 6 * plan_.bodies[jj];  // torque, force on the body
    const double* com = d.subtree_com + 3 * plan_.roots[jj];
    const double* at = d.site_xpos + 3 * plan_.sites[jj];
    const double* r = d.site_xmat + 9 * plan_.sites[jj];
    const double* f = ext + 3;
    // the torque about the site: τ + (c − p) × f
    const double a[3] = {com[0] - at[0], com[1] - at[1], com[2] - at[2]};
    const double m[3] = {ext[0] + (a[1] * f[2] - a[2] * f[1]), ext[1] + (a[2] * f[0] - a[0] * f[2]),
                         ext[2] + (a[0] * f[1] - a[1] * f[0])};
    // Rᵀ f, Rᵀ m in the site's frame, negated (the robot pushing the environment). Each entry as fused
    // multiply-adds in row order onto +0: numpy's matmul (OpenBLAS) in Sim.stacked_wrenches sums so on this
    // machine, which makes the two encoders' records equal bit for bit, zeros' signs included (a plain sum
    // differs in the last bit).
    double* w = measured_.data() + 6 * j;
    for (int c = 0; c < 3; ++c) {
      w[c] = -std::fma(f[2], r[6 + c], std::fma(f[1], r[3 + c], std::fma(f[0], r[c], 0.0)));
      w[3 + c] = -std::fma(m[2], r[6 + c], std::fma(m[1], r[3 + c], std::fma(m[0], r[c], 0.0)));
    }
    cop(w, measured_cop_.data() + 2 * j);
  }
  std::copy(measured_.data(), measured_.data() + measured_.size(), measured_out_);
}

void StateEncoder::check(const Sample& s) const {
  if (s.step_size != step_size_) throw Error(size_error("the step's output buffer", s.step_size, step_size_));
  if (s.measured != nullptr && s.measured_size != 6 * contacts_)
    throw Error(size_error("the measured wrenches", s.measured_size, 6 * contacts_));
  if (s.goals != nullptr && s.goals_size != goal_size_) throw Error(size_error("the goals", s.goals_size, goal_size_));
  if (s.scalars_size != static_cast<Eigen::Index>(plan_.scalars.size()))
    throw Error(size_error("the scalars", s.scalars_size, static_cast<Eigen::Index>(plan_.scalars.size())));
  if (s.ints_size != static_cast<Eigen::Index>(plan_.ints.size()))
    throw Error(size_error("the integers", s.ints_size, static_cast<Eigen::Index>(plan_.ints.size())));
}

void StateEncoder::encode(const Sample& s) {
  check(s);
  std::lock_guard<std::mutex> lock(mutex_);
  const auto view = controller_.rt_view();
  const RtController& rt = view.rt;
  const TaskStack& stack = rt.stack();
  const std::vector<Task>& tasks = stack.tasks();
  const StepLayout& layout = rt.layout();
  const StatePlan& p = plan_;
  std::uint8_t* record = record_;

  // Python's scalars and integers, the id (NUL-padded)
  for (std::size_t i = 0; i < p.scalars.size(); ++i) put(record, p.scalars[i], s.scalars[i]);
  for (std::size_t i = 0; i < p.ints.size(); ++i) {
    std::uint8_t* to = record + p.ints[i];
    const std::int64_t x = s.ints[i];
    if (p.int_sizes[i] == 8) {
      std::memcpy(to, &x, 8);
    } else if (p.int_sizes[i] == 4) {
      const auto x4 = static_cast<std::int32_t>(x);
      std::memcpy(to, &x4, 4);
    } else {
      *to = static_cast<std::uint8_t>(x);
    }
  }
  const std::size_t id = std::min(s.id_size, static_cast<std::size_t>(p.id_size));
  std::memcpy(record + p.last_command_id, s.id, id);
  std::memset(record + p.last_command_id + id, 0, static_cast<std::size_t>(p.id_size) - id);

  // q, v as MuJoCo's qpos, qvel: Pinocchio's base quaternion (x, y, z, w) → (w, x, y, z), the base linear
  // velocity from base to world axes
  const double* q_pin = rt.kinematics().q().data();
  const double* v_pin = rt.kinematics().v().data();
  double* q = at(record, p.q);
  std::copy(q_pin, q_pin + nq_, q);
  q[3] = q_pin[6];
  q[4] = q_pin[3];
  q[5] = q_pin[4];
  q[6] = q_pin[5];
  double* v = at(record, p.v);
  std::copy(v_pin + 3, v_pin + nv_, v + 3);
  rotate(q + 3, v_pin, v);

  put(record, p.com, rt.kinematics().com().data(), 3);
  const double* step = s.step;
  put(record, p.tau, step + layout.torque, k_);

  // per task: x_d, the goal, x; the errors, ẍ*, ẍ^opt (the task's rows); ‖ẍ^opt − ẍ*‖, kp, kv
  const TargetLayout& targets = stack.target_layout();
  const double* actual = stack.values().data();
  if (s.goals != nullptr) {  // new goals: into the record's form once
    const double* in = s.goals;
    double* out = goal_values_.data();
    for (const Task& task : tasks) {
      part_values(task, in, out);
      in += value_size(task);
      out += record_width(task);
    }
  }
  const double* goal = goal_values_.data();
  const std::vector<int>& bounds = stack.bounds();
  for (std::size_t i = 0; i < tasks.size(); ++i) {
    const Task& task = tasks[i];
    const int width = record_width(task);
    part_values(task, targets_ + targets.values[i], at(record, p.target[i]));
    put(record, p.goal[i], goal, width);
    part_values(task, actual, at(record, p.actual[i]));
    goal += width;
    actual += value_size(task);
    const int row = bounds[i];
    put(record, p.error[i], step + layout.errors + row, task.dim());
    put(record, p.ref[i], step + layout.reference + row, task.dim());
    put(record, p.opt[i], step + layout.xdd_opt + row, task.dim());
    put(record, p.amendment[i], step[layout.amendment + static_cast<int>(i)]);
    put(record, p.kp[i], stack.kp()[row]);  // a task's gains are the same on all its rows
    put(record, p.kv[i], stack.kv()[row]);
  }

  // per contact: F_c predicted and measured, their CoPs, the margins of eq. 15
  if (s.measured != nullptr) {
    std::copy(s.measured, s.measured + 6 * contacts_, measured_.data());
    for (int j = 0; j < contacts_; ++j) cop(measured_.data() + 6 * j, measured_cop_.data() + 2 * j);
  }
  for (std::size_t j = 0; j < static_cast<std::size_t>(contacts_); ++j) {
    const int c = static_cast<int>(j);
    const double* wrench = step + layout.contact_wrench + 6 * c;
    put(record, p.wrench_pred[j], wrench, 6);
    put(record, p.wrench_meas[j], measured_.data() + 6 * c, 6);
    cop(wrench, at(record, p.cop_pred[j]));
    put(record, p.cop_meas[j], measured_cop_.data() + 2 * c, 2);
    put(record, p.margin[j], step + layout.contact_margin + kRowsPerContact * c, kRowsPerContact);
  }
}

}  // namespace wbc
