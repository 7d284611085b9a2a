# controller._native: the native core of WBC Studio (controller/native/), a nanobind module on the C++ APIs of
# the Pinocchio and proxsuite wheels the Python side already uses. Built by scikit-build-core
# (`pip install -e .`); see controller/native/README.md.
#
# 3.22: proxsuite's CMake config asks for it.
cmake_minimum_required(VERSION 3.22...3.31)
project(wbc_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# No -march=native: Eigen's alignment must match what the wheel's libpinocchio_default.so was built with
# (the x86-64 baseline); a model or data crossing that boundary otherwise segfaults at once.

# At most two compile jobs in every build (pip's, a rebuild, a manual one): this machine has two cores and
# qp.cpp alone (proxsuite's dense solver) takes ~1 GB and ~35 s.
set(WBC_COMPILE_JOBS 2 CACHE STRING "Parallel compile jobs (Ninja job pool)")
set_property(GLOBAL APPEND PROPERTY JOB_POOLS wbc_compile=${WBC_COMPILE_JOBS})
set(CMAKE_JOB_POOL_COMPILE wbc_compile)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)

# Every cmeel.prefix on the building interpreter's sys.path (the isolated build environment with
# `pip install -e .`, the current one with --no-build-isolation).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE WBC_CMEEL_PREFIXES OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET COMMAND_ERROR_IS_FATAL ANY)
if(NOT WBC_CMEEL_PREFIXES)
  message(FATAL_ERROR "no cmeel.prefix on the sys.path of ${Python_EXECUTABLE}: "
                      "install libpinocchio, proxsuite and cmeel-eigen there (pyproject's build-system.requires)")
endif()
string(REPLACE ":" ";" WBC_CMEEL_PREFIXES "${WBC_CMEEL_PREFIXES}")
list(PREPEND CMAKE_PREFIX_PATH ${WBC_CMEEL_PREFIXES})

find_package(Eigen3 3.4 CONFIG REQUIRED)
set(Boost_NO_WARN_NEW_VERSIONS ON)  # CMake < 3.30's FindBoost does not know Boost 1.90
find_package(pinocchio 4.1 CONFIG REQUIRED)
find_package(proxsuite 0.8 CONFIG REQUIRED COMPONENTS proxsuite)  # all components would also want simde

# The core: one translation unit per concept, mirroring controller/wbc (and the parts of controller/bus it
# serves), built at -O3 and in parallel. pinocchio_default brings the wheel's defines, among them
# PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: Pinocchio's algorithms are extern templates resolved from
# libpinocchio_default.so, not compiled here.
set(WBC_NATIVE controller/native)
add_library(wbc_core STATIC
  ${WBC_NATIVE}/model.cpp
  ${WBC_NATIVE}/kinematics.cpp
  ${WBC_NATIVE}/contacts.cpp
  ${WBC_NATIVE}/tasks.cpp
  ${WBC_NATIVE}/qp_terms.cpp
  ${WBC_NATIVE}/linalg.cpp
  ${WBC_NATIVE}/priority.cpp
  ${WBC_NATIVE}/dynamics.cpp
  ${WBC_NATIVE}/capture.cpp
  ${WBC_NATIVE}/qp.cpp
  ${WBC_NATIVE}/dense_qp.cpp
  ${WBC_NATIVE}/joint_space.cpp
  ${WBC_NATIVE}/baselines.cpp
  ${WBC_NATIVE}/step.cpp
  ${WBC_NATIVE}/nonrt_thread.cpp
  ${WBC_NATIVE}/controller.cpp
  ${WBC_NATIVE}/state_encoder.cpp)
target_include_directories(wbc_core PUBLIC ${WBC_NATIVE})
set_target_properties(wbc_core PROPERTIES
  POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(wbc_core PUBLIC Eigen3::Eigen PRIVATE pinocchio::pinocchio_default proxsuite::proxsuite)
target_compile_options(wbc_core PRIVATE -O3 -Wall -Wextra)

# The binding: sees only controller.hpp (Eigen and the standard library), never Pinocchio or proxsuite.
nanobind_add_module(_native NB_STATIC ${WBC_NATIVE}/binding.cpp)
target_link_libraries(_native PRIVATE wbc_core)

# RPATH: installed as <site-packages>/controller/_native*.so, the wheels' libraries are in
# <site-packages>/cmeel.prefix/lib. An editable install may load the module from elsewhere: add the target
# environment's absolute library directory then (the purelib of the interpreter that builds: with build
# isolation still the target environment, not the throw-away build environment).
set(WBC_RPATH "$ORIGIN/../cmeel.prefix/lib")
if(SKBUILD_STATE STREQUAL "editable")
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    OUTPUT_VARIABLE WBC_PURELIB OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
  list(APPEND WBC_RPATH "${WBC_PURELIB}/cmeel.prefix/lib")
endif()
set_target_properties(_native PROPERTIES INSTALL_RPATH "${WBC_RPATH}")

install(TARGETS _native LIBRARY DESTINATION controller)
