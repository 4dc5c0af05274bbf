# Test drivers of the native FMUs (built by tests/native/conftest.py).
#
#   cmake -S tests/native/c -B BUILD -DFMUS="BeltDrive;Nothing" -DBeltDrive_SOURCES=DIR
#         -DNothing_SOURCES=DIR -DSANITIZERS=address,undefined,float-cast-overflow
#
# For each FMU M: the library M (the FMU's own sources/, compiled with the sanitizers), and the
# drivers scenario_M and fuzz_M (compiled with M's generated variable table, same sanitizers).
cmake_minimum_required(VERSION 3.15)
project(vs_native_tests C)

set(FMUS "" CACHE STRING "model identifiers")
set(SANITIZERS "address,undefined" CACHE STRING "-fsanitize= list (empty: none)")
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

set(FLAGS -g -O1 -fno-omit-frame-pointer -Wall -Wextra -Wpedantic -Werror)
if(SANITIZERS)
  list(APPEND FLAGS -fsanitize=${SANITIZERS} -fno-sanitize-recover=all)
  set(LINK_FLAGS -fsanitize=${SANITIZERS})
endif()

foreach(M ${FMUS})
  set(SRC ${${M}_SOURCES})
  file(GLOB FMU_C ${SRC}/*.c)
  add_library(${M} SHARED ${FMU_C})
  target_include_directories(${M} PRIVATE ${SRC})
  target_compile_options(${M} PRIVATE ${FLAGS})
  target_link_options(${M} PRIVATE ${LINK_FLAGS})
  target_link_libraries(${M} PRIVATE m)
  set_target_properties(${M} PROPERTIES PREFIX "" LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib_${M})
  foreach(DRIVER scenario fuzz)
    add_executable(${DRIVER}_${M} ${CMAKE_CURRENT_SOURCE_DIR}/${DRIVER}.c ${SRC}/model_variables.c)
    target_include_directories(${DRIVER}_${M} PRIVATE ${SRC} ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_definitions(${DRIVER}_${M} PRIVATE _POSIX_C_SOURCE=200809L)
    target_compile_options(${DRIVER}_${M} PRIVATE ${FLAGS})
    target_link_options(${DRIVER}_${M} PRIVATE ${LINK_FLAGS})
    target_link_libraries(${DRIVER}_${M} PRIVATE ${CMAKE_DL_LIBS} pthread m)
  endforeach()
endforeach()
