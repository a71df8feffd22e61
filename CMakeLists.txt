cmake_minimum_required(VERSION 3.20)
project(gard C)

# Host builds run the C tests under ctest; cross builds (cmake/arm-none-eabi.cmake)
# build the libraries and firmware only.
option(GARD_BUILD_TESTS "Build the C unit tests" ON)
option(GARD_SANITIZE "Build everything with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GARD_FUZZ "Build the libFuzzer harnesses (needs clang)" OFF)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)

# One warning set for every C target of the project (docs/hardware.md, "C conventions").
# -ffp-contract=off: no fused multiply-add, so the host and the Cortex-M4F
# round identically (golden vectors must match bit for bit).
set(GARD_WARNINGS -Wall -Wextra -Wconversion -Wdouble-promotion -Wshadow
    -Wstrict-prototypes -Wmissing-prototypes -pedantic -Werror)
set(GARD_FP_FLAGS -ffp-contract=off -fno-math-errno)

if(CMAKE_CROSSCOMPILING)
  set(GARD_BUILD_TESTS OFF)
endif()
if(GARD_SANITIZE OR GARD_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()
if(GARD_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(c_core)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/firmware/CMakeLists.txt)
  add_subdirectory(firmware)
endif()
