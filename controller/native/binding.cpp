// controller._native: the nanobind module. It only binds (style habit 17): every computation releases the
// GIL, wbc::Error becomes controller.errors.WbcError with its message, std::invalid_argument a ValueError.
// Inputs are Eigen::Ref (no copy for contiguous float64); per-tick outputs go into the caller's buffers.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include "controller.hpp"
#include "errors.hpp"
#include "linalg.hpp"
#include "priority.hpp"
#include "state_encoder.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Release = nb::call_guard<nb::gil_scoped_release>;
using ConstRef = Eigen::Ref<const Eigen::VectorXd>;
using OutRef = Eigen::Ref<Eigen::VectorXd>;

// Immutable once adopted: Python sees a handle with read-only copies of its matrices.
using Snapshot = wbc::DynamicsSnapshot;

std::shared_ptr<Snapshot> mutable_handle(const wbc::SnapshotPtr& snap) { return std::const_pointer_cast<Snapshot>(snap); }

const char* const kQpStatusNames[] = {
    "PROXQP_SOLVED",          "PROXQP_MAX_ITER_REACHED", "PROXQP_PRIMAL_INFEASIBLE",
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE", "PROXQP_DUAL_INFEASIBLE", "PROXQP_NOT_RUN"};

}  // namespace

NB_MODULE(_native, m) {
  m.doc() = "WBC Studio's native core: the paper's controller on Pinocchio's and proxsuite's C++ APIs";

  // A reference kept for the process's life (never released: the translator may run until exit).
  static PyObject* wbc_error = nb::object(nb::module_::import_("controller.errors").attr("WbcError")).release().ptr();
  nb::register_exception_translator(
      [](const std::exception_ptr& p, void*) {
        try {
          std::rethrow_exception(p);
        } catch (const wbc::Error& e) {
          PyErr_SetString(wbc_error, e.what());
        }
      });

  nb::list names;
  for (const char* name : kQpStatusNames) names.append(name);
  m.attr("QP_STATUS_NAMES") = nb::tuple(names);

  nb::class_<wbc::ModelSpec>(m, "ModelSpec")
      .def(nb::init<>())
      .def_rw("joint_names", &wbc::ModelSpec::joint_names)
      .def_rw("joint_types", &wbc::ModelSpec::joint_types)
      .def_rw("parents", &wbc::ModelSpec::parents)
      .def_rw("joint_axes", &wbc::ModelSpec::joint_axes)
      .def_rw("joint_translations", &wbc::ModelSpec::joint_translations)
      .def_rw("joint_rotations", &wbc::ModelSpec::joint_rotations)
      .def_rw("masses", &wbc::ModelSpec::masses)
      .def_rw("levers", &wbc::ModelSpec::levers)
      .def_rw("inertias", &wbc::ModelSpec::inertias)
      .def_rw("frame_names", &wbc::ModelSpec::frame_names)
      .def_rw("frame_parent_joints", &wbc::ModelSpec::frame_parent_joints)
      .def_rw("frame_parent_frames", &wbc::ModelSpec::frame_parent_frames)
      .def_rw("frame_types", &wbc::ModelSpec::frame_types)
      .def_rw("frame_translations", &wbc::ModelSpec::frame_translations)
      .def_rw("frame_rotations", &wbc::ModelSpec::frame_rotations)
      .def_rw("armature", &wbc::ModelSpec::armature)
      .def_rw("gravity", &wbc::ModelSpec::gravity);

  nb::class_<wbc::TaskSpec>(m, "TaskSpec")
      .def(nb::init<>())
      .def_rw("name", &wbc::TaskSpec::name)
      .def_rw("kind", &wbc::TaskSpec::kind)
      .def_rw("frame_id", &wbc::TaskSpec::frame_id)
      .def_rw("rows", &wbc::TaskSpec::rows)
      .def_rw("priority", &wbc::TaskSpec::priority)
      .def_rw("kp", &wbc::TaskSpec::kp)
      .def_rw("kv", &wbc::TaskSpec::kv)
      .def_rw("amend", &wbc::TaskSpec::amend)
      .def_rw("accel_limit", &wbc::TaskSpec::accel_limit);

  nb::class_<wbc::ContactSpec>(m, "ContactSpec")
      .def(nb::init<>())
      .def_rw("name", &wbc::ContactSpec::name)
      .def_rw("frame_id", &wbc::ContactSpec::frame_id)
      .def_rw("mu", &wbc::ContactSpec::mu)
      .def_rw("fz_max", &wbc::ContactSpec::fz_max)
      .def_rw("cop_x_min", &wbc::ContactSpec::cop_x_min)
      .def_rw("cop_x_max", &wbc::ContactSpec::cop_x_max)
      .def_rw("cop_y_min", &wbc::ContactSpec::cop_y_min)
      .def_rw("cop_y_max", &wbc::ContactSpec::cop_y_max);

  nb::class_<wbc::Settings>(m, "Settings")
      .def(nb::init<>())
      .def_rw("decomposition", &wbc::Settings::decomposition)
      .def_rw("resolution", &wbc::Settings::resolution)
      .def_rw("wrench_cost", &wbc::Settings::wrench_cost)
      .def_rw("wrench_scale", &wbc::Settings::wrench_scale)
      .def_rw("qp_eps_abs", &wbc::Settings::qp_eps_abs)
      .def_rw("qp_max_iter", &wbc::Settings::qp_max_iter)
      .def_rw("capture_gain", &wbc::Settings::capture_gain)
      .def_rw("capture_margin", &wbc::Settings::capture_margin)
      .def_rw("joint_limit_kp", &wbc::Settings::joint_limit_kp)
      .def_rw("joint_limit_kv", &wbc::Settings::joint_limit_kv)
      .def_rw("joint_limit_margin", &wbc::Settings::joint_limit_margin);

  nb::class_<wbc::ControllerSpec>(m, "ControllerSpec")
      .def(nb::init<>())
      .def_rw("model", &wbc::ControllerSpec::model)
      .def_rw("tasks", &wbc::ControllerSpec::tasks)
      .def_rw("contacts", &wbc::ControllerSpec::contacts)
      .def_rw("torque_limit", &wbc::ControllerSpec::torque_limit)
      .def_rw("joint_lower", &wbc::ControllerSpec::joint_lower)
      .def_rw("joint_upper", &wbc::ControllerSpec::joint_upper)
      .def_rw("task_weights", &wbc::ControllerSpec::task_weights)
      .def_rw("contact_weight", &wbc::ControllerSpec::contact_weight)
      .def_rw("settings", &wbc::ControllerSpec::settings);

  nb::class_<wbc::Robot::TaskEvaluation>(m, "TaskEvaluation")
      .def_ro("error", &wbc::Robot::TaskEvaluation::error)
      .def_ro("velocity", &wbc::Robot::TaskEvaluation::velocity)
      .def_ro("drift", &wbc::Robot::TaskEvaluation::drift)
      .def_ro("reference", &wbc::Robot::TaskEvaluation::reference)
      .def_ro("values", &wbc::Robot::TaskEvaluation::values)
      .def_ro("jacobian", &wbc::Robot::TaskEvaluation::jacobian);

  nb::class_<wbc::Robot>(m, "Robot")
      .def(nb::init<const wbc::ModelSpec&>(), "spec"_a, Release())
      .def_prop_ro("nq", &wbc::Robot::nq)
      .def_prop_ro("nv", &wbc::Robot::nv)
      .def_prop_ro("njoints", &wbc::Robot::njoints)
      .def_prop_ro("nframes", &wbc::Robot::nframes)
      .def("frame_names", &wbc::Robot::frame_names)
      .def("frame_parent_joints", &wbc::Robot::frame_parent_joints)
      .def("body_masses", &wbc::Robot::body_masses)
      .def("body_inertias", &wbc::Robot::body_inertias)
      .def("crba", &wbc::Robot::crba, "q"_a, Release())
      .def("rnea", &wbc::Robot::rnea, "q"_a, "v"_a, "a"_a, Release())
      .def("minverse", &wbc::Robot::minverse, "q"_a, Release())
      .def("frame_jacobian", &wbc::Robot::frame_jacobian, "q"_a, "frame"_a, "local"_a, Release())
      .def("frame_placement", &wbc::Robot::frame_placement, "q"_a, "frame"_a, Release())
      .def("com_jacobian", &wbc::Robot::com_jacobian, "q"_a, Release())
      .def("com", &wbc::Robot::com, "q"_a, Release())
      .def("evaluate_tasks", &wbc::Robot::evaluate_tasks, "tasks"_a, "q"_a, "v"_a, "targets"_a, Release());

  nb::class_<Snapshot>(m, "DynamicsSnapshot")
      .def(nb::init<>())
      .def_rw("tick", &Snapshot::tick)
      .def_rw("q", &Snapshot::q)
      .def_rw("jbar_c_t", &Snapshot::jbar_c_t)
      .def_rw("lambda_c", &Snapshot::lambda_c)
      .def_rw("jbar_c_t_s", &Snapshot::jbar_c_t_s)
      .def_rw("j_phi", &Snapshot::j_phi)
      .def_rw("j_jbar_c", &Snapshot::j_jbar_c)
      .def_rw("s_phi", &Snapshot::s_phi)
      .def_rw("t_tasks", &Snapshot::t_tasks)
      .def_rw("t_w", &Snapshot::t_w)
      .def_rw("grasp", &Snapshot::grasp)
      .def_rw("lambdas", &Snapshot::lambdas)
      .def_rw("task_full_rank", &Snapshot::task_full_rank)
      .def_rw("w_rank", &Snapshot::w_rank)
      .def_rw("compute_ns", &Snapshot::compute_ns)
      .def_prop_ro("task_bounds", [](const Snapshot& s) { return s.task_bounds; })
      .def_prop_ro("has_qp_terms", [](const Snapshot& s) { return s.has_qp_terms; })
      .def_prop_ro("t_rho", [](const Snapshot& s) { return s.qp_terms.t_rho; })
      .def_prop_ro("e", [](const Snapshot& s) { return s.qp_terms.e; })
      .def_prop_ro("pe", [](const Snapshot& s) { return s.qp_terms.pe; })
      .def_prop_ro("epe", [](const Snapshot& s) { return s.qp_terms.epe; })
      .def_prop_ro("c_contact", [](const Snapshot& s) { return s.qp_terms.c_contact; })
      .def_prop_ro("wt", [](const Snapshot& s) { return s.qp_terms.wt; });

  nb::class_<wbc::StepInfo>(m, "StepInfo")
      .def_ro("qp_ok", &wbc::StepInfo::qp_ok)
      .def_ro("qp_status", &wbc::StepInfo::qp_status)
      .def_ro("qp_iterations", &wbc::StepInfo::qp_iterations)
      .def_ro("snapshot_tick", &wbc::StepInfo::snapshot_tick)
      .def_ro("rt_ns", &wbc::StepInfo::rt_ns)
      .def_ro("shared_ns", &wbc::StepInfo::shared_ns);

  nb::class_<wbc::QpProblem>(m, "QpProblem")
      .def_ro("h", &wbc::QpProblem::h)
      .def_ro("g", &wbc::QpProblem::g)
      .def_ro("a", &wbc::QpProblem::a)
      .def_ro("b", &wbc::QpProblem::b)
      .def_ro("c", &wbc::QpProblem::c)
      .def_ro("l", &wbc::QpProblem::l)
      .def_ro("u", &wbc::QpProblem::u);

  nb::class_<wbc::Controller>(m, "Controller")
      .def(nb::init<const wbc::ControllerSpec&>(), "spec"_a, Release())
      .def_prop_ro("nq", &wbc::Controller::nq)
      .def_prop_ro("nv", &wbc::Controller::nv)
      .def_prop_ro("task_rows", &wbc::Controller::task_rows)
      .def_prop_ro("target_size", &wbc::Controller::target_size)
      .def_prop_ro("step_size", &wbc::Controller::step_size)
      .def("target_offsets", &wbc::Controller::target_offsets)
      .def("step_offsets", &wbc::Controller::step_offsets)
      .def(
          "snapshot",
          [](wbc::Controller& self, const ConstRef& q, long tick, const std::string& resolution) {
            return mutable_handle(self.snapshot(q, tick, resolution));
          },
          "q"_a, "tick"_a, "resolution"_a = "", Release())
      .def("snapshot_begin", &wbc::Controller::snapshot_begin, "q"_a, "tick"_a, "resolution"_a = "", Release())
      .def(
          "snapshot_end", [](wbc::Controller& self) { return mutable_handle(self.snapshot_end()); }, Release())
      .def(
          "adopt", [](const wbc::Controller& self, const Snapshot& snap) { return mutable_handle(self.adopt(snap)); },
          "snapshot"_a, Release())
      .def("prepare", [](wbc::Controller& self, const std::shared_ptr<Snapshot>& snap) { self.prepare(snap); },
           "snapshot"_a, Release())
      .def(
          "step",
          [](wbc::Controller& self, const ConstRef& q, const ConstRef& v, const ConstRef& targets,
             const std::shared_ptr<Snapshot>& snap, bool measured, OutRef out) {
            return self.step(q, v, targets, snap, measured, out);
          },
          "q"_a, "v"_a, "targets"_a, "snapshot"_a, "measured"_a, "out"_a.noconvert(), Release())
      .def("measure", &wbc::Controller::measure, "q"_a, "v"_a, Release())
      .def("hold_targets", &wbc::Controller::hold_targets, "q"_a, "v"_a, "out"_a.noconvert(), Release())
      .def("renew", &wbc::Controller::renew, Release())
      .def("reset", &wbc::Controller::reset, Release())
      .def("set_weights", &wbc::Controller::set_weights, "task_weights"_a, "contact_weight"_a, Release())
      .def("set_method", &wbc::Controller::set_method, "name"_a, Release())
      .def("set_baseline_weights", &wbc::Controller::set_baseline_weights, "task_weights"_a, "contact_weight"_a,
           Release())
      .def_prop_ro("hqp_levels", &wbc::Controller::hqp_levels)
      .def("hqp_level_z", &wbc::Controller::hqp_level_z, "level"_a)
      .def("set_torque_limit", &wbc::Controller::set_torque_limit, "limit"_a, Release())
      .def("set_gains", &wbc::Controller::set_gains, "task"_a, "kp"_a, "kv"_a, Release())
      .def("com", &wbc::Controller::com, Release())
      .def("com_velocity", &wbc::Controller::com_velocity, Release())
      .def("task_values", &wbc::Controller::task_values, Release())
      .def("h", &wbc::Controller::h, Release())
      .def("placement", &wbc::Controller::placement, "frame"_a, Release())
      .def("qp_problem", &wbc::Controller::qp_problem, Release())
      .def_prop_ro("qp_n_var", &wbc::Controller::qp_n_var)
      .def_prop_ro("qp_retries", &wbc::Controller::qp_retries)
      .def_prop_ro("qp_joint_relaxations", &wbc::Controller::qp_joint_relaxations)
      .def_prop_ro("qp_cost_scale", &wbc::Controller::qp_cost_scale);

  // ---- native-snapshot: linalg.hpp and priority.hpp as module functions, for the tests that compare them
  // with controller/wbc/linalg.py and priority.py (inputs copied to column-major as needed).
  using MatRef = Eigen::Ref<const Eigen::MatrixXd>;
  nb::class_<wbc::RankRevealing>(m, "RankRevealing")
      .def_ro("rank", &wbc::RankRevealing::rank)
      .def_ro("pinv", &wbc::RankRevealing::pinv)
      .def_ro("null_basis", &wbc::RankRevealing::null_basis)
      .def_ro("range_basis", &wbc::RankRevealing::range_basis);
  m.def(
      "cod",
      [](const MatRef& y, double rtol) {
        wbc::RankRevealing out;
        wbc::cod(y, out, rtol);
        return out;
      },
      "y"_a, "rtol"_a = wbc::kDefaultRtol, Release());
  m.def(
      "cod_symmetric",
      [](const MatRef& w, double rtol) {
        wbc::RankRevealing out;
        wbc::cod_symmetric(w, out, rtol);
        return out;
      },
      "w"_a, "rtol"_a = wbc::kDefaultRtol, Release());
  m.def(
      "svd_rank_revealing",
      [](const MatRef& y, double rtol) {
        wbc::RankRevealing out;
        wbc::svd_rank_revealing(y, out, rtol);
        return out;
      },
      "y"_a, "rtol"_a = wbc::kDefaultRtol, Release());
  m.def(
      "rank_revealing",
      [](const MatRef& y, const std::string& decomposition, double rtol, bool symmetric) {
        wbc::RankRevealing out;
        wbc::rank_revealing(y, decomposition, out, rtol, symmetric);
        return out;
      },
      "y"_a, "decomposition"_a = "cod", "rtol"_a = wbc::kDefaultRtol, "symmetric"_a = false, Release());
  // (inverse, full_rank); scale None: no absolute test (linalg.spd_inverse's scale=None)
  m.def(
      "spd_inverse",
      [](const MatRef& a, const std::string& decomposition, double rcond, const nb::object& scale) {
        const double s = scale.is_none() ? -1.0 : nb::cast<double>(scale);
        Eigen::MatrixXd inverse(a.rows(), a.rows());
        bool full = false;
        {
          nb::gil_scoped_release release;
          full = wbc::spd_inverse(a, decomposition, inverse, rcond, s);
        }
        return nb::make_tuple(nb::cast(std::move(inverse)), full);
      },
      "m"_a, "decomposition"_a = "cod", "rcond"_a = wbc::kDefaultRcond, "scale"_a = nb::none());
  nb::class_<wbc::PriorityMaps>(m, "PriorityMaps")
      .def_ro("t_all", &wbc::PriorityMaps::t_all)
      .def_ro("lambdas", &wbc::PriorityMaps::lambdas)
      .def_ro("full_rank", &wbc::PriorityMaps::full_rank)
      .def_ro("stacked", &wbc::PriorityMaps::stacked);
  // bounds: the task row offsets (m + 1); scales: [] for priority.py's scales=None
  m.def(
      "priority_maps",
      [](const MatRef& m_all, const MatRef& jt_all, const std::vector<int>& bounds, const MatRef& w,
         const std::vector<bool>& is_force, const std::string& decomposition, const std::vector<double>& scales) {
        wbc::PriorityMaps out;
        wbc::priority_maps(m_all, jt_all, bounds, w, is_force, decomposition, scales, out);
        return out;
      },
      "m_all"_a, "jt_all"_a, "bounds"_a, "w"_a, "is_force"_a, "decomposition"_a = "cod",
      "scales"_a = std::vector<double>(), Release());
  // ---- end native-snapshot
  // ---- RT step (step.cpp, qp.cpp): readouts beyond the facade's first set, added to the bound Controller
  {
    const nb::handle controller = nb::type<wbc::Controller>();
    nb::cpp_function_def([](const wbc::Controller& self) { return self.qp_rho(); }, nb::scope(controller),
                         nb::name("qp_rho"), nb::is_method());
  }
  // ---- end of the RT step's block
  // ---- state encoder (state_encoder.cpp): controller/bus/state_record.py's StateEncoder, one call a sample.
  // Arrays are taken as they are (float64 or uint8, contiguous: no conversion, no copy); the targets, the
  // record and MuJoCo's arrays are handed once (kept alive with the encoder); the scalars and the integers as
  // tuples, read before the GIL is released; encode returns the record's bytes (the sample).
  {
    nb::class_<wbc::StatePlan>(m, "StatePlan")
        .def(nb::init<>())
        .def_rw("itemsize", &wbc::StatePlan::itemsize)
        .def_rw("scalars", &wbc::StatePlan::scalars)
        .def_rw("ints", &wbc::StatePlan::ints)
        .def_rw("int_sizes", &wbc::StatePlan::int_sizes)
        .def_rw("q", &wbc::StatePlan::q)
        .def_rw("v", &wbc::StatePlan::v)
        .def_rw("com", &wbc::StatePlan::com)
        .def_rw("tau", &wbc::StatePlan::tau)
        .def_rw("target", &wbc::StatePlan::target)
        .def_rw("goal", &wbc::StatePlan::goal)
        .def_rw("actual", &wbc::StatePlan::actual)
        .def_rw("error", &wbc::StatePlan::error)
        .def_rw("ref", &wbc::StatePlan::ref)
        .def_rw("opt", &wbc::StatePlan::opt)
        .def_rw("amendment", &wbc::StatePlan::amendment)
        .def_rw("kp", &wbc::StatePlan::kp)
        .def_rw("kv", &wbc::StatePlan::kv)
        .def_rw("wrench_pred", &wbc::StatePlan::wrench_pred)
        .def_rw("wrench_meas", &wbc::StatePlan::wrench_meas)
        .def_rw("cop_pred", &wbc::StatePlan::cop_pred)
        .def_rw("cop_meas", &wbc::StatePlan::cop_meas)
        .def_rw("margin", &wbc::StatePlan::margin)
        .def_rw("last_command_id", &wbc::StatePlan::last_command_id)
        .def_rw("id_size", &wbc::StatePlan::id_size)
        .def_rw("sites", &wbc::StatePlan::sites)
        .def_rw("bodies", &wbc::StatePlan::bodies)
        .def_rw("roots", &wbc::StatePlan::roots);
    using F64 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
    using Bytes = nb::ndarray<std::uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
    using Rows = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
    using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
    constexpr std::size_t kMaxFields = 256;  // scalars and integers handed in one sample
    nb::class_<wbc::StateEncoder>(m, "StateEncoder")
        .def(
            "__init__",
            [](wbc::StateEncoder* self, const wbc::Controller& controller, wbc::StatePlan plan, const F64& targets,
               const Bytes& record) {
              new (self) wbc::StateEncoder(controller, std::move(plan), targets.data(),
                                           static_cast<Eigen::Index>(targets.shape(0)), record.data(),
                                           static_cast<Eigen::Index>(record.shape(0)));
            },
            "controller"_a, "plan"_a, "targets"_a.noconvert(), "record"_a.noconvert(), nb::keep_alive<1, 2>(),
            nb::keep_alive<1, 4>(), nb::keep_alive<1, 5>(), Release())
        .def_prop_ro("goal_size", &wbc::StateEncoder::goal_size)
        .def(
            "encode",
            [](wbc::StateEncoder& self, const F64& step, const F64& measured, const F64& goals,
               const nb::tuple& scalars, const nb::tuple& ints, const nb::bytes& id) {
              const std::size_t ns = nb::len(scalars), ni = nb::len(ints);
              if (ns > kMaxFields || ni > kMaxFields)
                throw wbc::Error("state sample: more than " + std::to_string(kMaxFields) + " scalars or integers");
              double scalar[kMaxFields];
              std::int64_t integer[kMaxFields];
              for (std::size_t i = 0; i < ns; ++i) {
                scalar[i] = PyFloat_AsDouble(PyTuple_GET_ITEM(scalars.ptr(), static_cast<Py_ssize_t>(i)));
                if (scalar[i] == -1.0 && PyErr_Occurred()) {
                  PyErr_Clear();
                  throw wbc::Error("state sample: scalar #" + std::to_string(i) + " is not a number");
                }
              }
              for (std::size_t i = 0; i < ni; ++i) {
                integer[i] = PyLong_AsLongLong(PyTuple_GET_ITEM(ints.ptr(), static_cast<Py_ssize_t>(i)));
                if (integer[i] == -1 && PyErr_Occurred()) {
                  PyErr_Clear();
                  throw wbc::Error("state sample: integer #" + std::to_string(i) + " is not an integer");
                }
              }
              wbc::StateEncoder::Sample s{};
              s.step = step.data(), s.step_size = static_cast<Eigen::Index>(step.shape(0));
              if (measured.is_valid())
                s.measured = measured.data(), s.measured_size = static_cast<Eigen::Index>(measured.shape(0));
              if (goals.is_valid()) s.goals = goals.data(), s.goals_size = static_cast<Eigen::Index>(goals.shape(0));
              s.scalars = scalar, s.scalars_size = static_cast<Eigen::Index>(ns);
              s.ints = integer, s.ints_size = static_cast<Eigen::Index>(ni);
              s.id = id.c_str(), s.id_size = id.size();
              {
                nb::gil_scoped_release release;
                self.encode(s);
              }
              return nb::bytes(reinterpret_cast<const char*>(self.record()),
                               static_cast<std::size_t>(self.plan().itemsize));  // the sample
            },
            "step"_a.noconvert(), "measured"_a.noconvert().none(), "goals"_a.noconvert().none(), "scalars"_a,
            "ints"_a, "id"_a)
        .def(
            "bind",
            [](wbc::StateEncoder& self, const Rows& cfrc_ext, const Rows& subtree_com, const Rows& site_xpos,
               const Rows& site_xmat, const Out& out) {
              if (cfrc_ext.shape(1) != 6 || subtree_com.shape(1) != 3 || site_xpos.shape(1) != 3 ||
                  site_xmat.shape(1) != 9 || subtree_com.shape(0) != cfrc_ext.shape(0) ||
                  site_xmat.shape(0) != site_xpos.shape(0))
                throw wbc::Error("MuJoCo's data: cfrc_ext (nbody, 6), subtree_com (nbody, 3), site_xpos (nsite, 3) "
                                 "and site_xmat (nsite, 9) expected");
              const wbc::ContactData data{cfrc_ext.data(), subtree_com.data(), site_xpos.data(), site_xmat.data(),
                                          static_cast<Eigen::Index>(cfrc_ext.shape(0)),
                                          static_cast<Eigen::Index>(site_xpos.shape(0))};
              self.bind(data, out.data(), static_cast<Eigen::Index>(out.shape(0)));
            },
            "cfrc_ext"_a.noconvert(), "subtree_com"_a.noconvert(), "site_xpos"_a.noconvert(),
            "site_xmat"_a.noconvert(), "out"_a.noconvert(), nb::keep_alive<1, 2>(), nb::keep_alive<1, 3>(),
            nb::keep_alive<1, 4>(), nb::keep_alive<1, 5>(), nb::keep_alive<1, 6>(), Release())
        .def("measure", &wbc::StateEncoder::measure, Release());
    // the conversions the encoder makes, for the tests that compare them with MuJoCo's
    m.def(
        "mat2quat",
        [](const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>& r) {
          Eigen::Vector4d quat;
          wbc::mat2quat(r.data(), quat.data());
          return quat;
        },
        "rotation"_a);
    m.def(
        "rotate",
        [](const Eigen::Vector4d& quat, const Eigen::Vector3d& v) {
          Eigen::Vector3d out;
          wbc::rotate(quat.data(), v.data(), out.data());
          return out;
        },
        "quat"_a, "v"_a);
  }
  // ---- end state encoder
}
