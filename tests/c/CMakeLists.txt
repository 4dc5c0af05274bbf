# Checks of the compiled kernel from C alone: tests/c/kernel_driver.c linked with the package's
# vs_kernel.c, vs_frame.c and vs_truncation.c, once under AddressSanitizer + UndefinedBehaviorSanitizer and once optimized,
# both with warnings as errors. Run by tests/test_kernel_c.py (cmake, cmake --build, ctest).
cmake_minimum_required(VERSION 3.13)
project(vs_kernel_checks C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(KERNEL_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../../fmu_src/viscostring/core/kernel" CACHE PATH
    "directory of vs_kernel.c, vs_frame.c and their headers")

set(STRICT_WARNINGS -Wall -Wextra -pedantic -Werror -ffp-contract=off)
set(SANITIZERS -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all)
# the configuration of the library the Python binding loads (setup.py): exported API and the
# default malloc allocator of vs_model_create, which the driver exercises
add_compile_definitions(VS_KERNEL_SHARED=1)

add_executable(kernel_driver_sanitized kernel_driver.c ${KERNEL_DIR}/vs_kernel.c ${KERNEL_DIR}/vs_frame.c
               ${KERNEL_DIR}/vs_truncation.c)
target_include_directories(kernel_driver_sanitized PRIVATE ${KERNEL_DIR})
target_compile_options(kernel_driver_sanitized PRIVATE ${STRICT_WARNINGS} -O1 -g -fno-omit-frame-pointer
                       ${SANITIZERS})
target_link_options(kernel_driver_sanitized PRIVATE ${SANITIZERS})
target_link_libraries(kernel_driver_sanitized PRIVATE m)

add_executable(kernel_driver_optimized kernel_driver.c ${KERNEL_DIR}/vs_kernel.c ${KERNEL_DIR}/vs_frame.c
               ${KERNEL_DIR}/vs_truncation.c)
target_include_directories(kernel_driver_optimized PRIVATE ${KERNEL_DIR})
target_compile_options(kernel_driver_optimized PRIVATE ${STRICT_WARNINGS} -O3)
target_link_libraries(kernel_driver_optimized PRIVATE m)

enable_testing()
add_test(NAME sanitized COMMAND kernel_driver_sanitized)
add_test(NAME optimized COMMAND kernel_driver_optimized)
