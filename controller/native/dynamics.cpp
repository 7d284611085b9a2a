// placeholder: implemented on its own branch
#include "dynamics.hpp"
#include "errors.hpp"
namespace wbc {
SnapshotPtr compute_snapshot(Kinematics&, TaskStack&, const std::vector<PlaneContact>&, const Eigen::Ref<const Eigen::VectorXd>&, long, const std::string&, const std::string&, const QpTermsSpec&) { throw Error("native snapshot: not built yet"); }
}
