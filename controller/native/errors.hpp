// The native core's one exception: the binding raises it as controller.errors.WbcError, with the message
// the Python implementation gives for the same problem.
#pragma once

#include <stdexcept>
#include <string>

namespace wbc {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace wbc
