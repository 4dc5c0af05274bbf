# The C timing drivers of benchmarks/bench_native.py (one FMU) and bench_native_belt.py (a
# system of FMUs under a C co-simulation host); optimized, no sanitizers.
#   cmake -S benchmarks/native -B BUILD -DFMI_HEADERS=<fmpy>/c-code && cmake --build BUILD
cmake_minimum_required(VERSION 3.15)
project(vs_native_bench C)
set(FMI_HEADERS "" CACHE PATH "folder with fmi2Functions.h")
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_executable(bench_driver bench_driver.c)
target_include_directories(bench_driver PRIVATE ${FMI_HEADERS})
target_compile_definitions(bench_driver PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(bench_driver PRIVATE ${CMAKE_DL_LIBS})
add_executable(cosim_driver cosim_driver.c)
target_include_directories(cosim_driver PRIVATE ${FMI_HEADERS})
target_compile_definitions(cosim_driver PRIVATE _POSIX_C_SOURCE=200809L)
target_link_libraries(cosim_driver PRIVATE ${CMAKE_DL_LIBS} m)
