// placeholder: implemented on its own branch
#include "capture.hpp"
#include "errors.hpp"
