// placeholder: implemented on its own branch
#include "priority.hpp"
#include "errors.hpp"
