// placeholder: implemented on its own branch
#include "linalg.hpp"
#include "errors.hpp"
