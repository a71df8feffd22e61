# An engineer's own firmware project, as small as can be: it uses the installed
# GARD C libraries (cmake --install; docs/architecture.md, "The C libraries in your
# own firmware"). tests/test_cmake_package.py builds it for the host and for the
# STM32F405 (the project's cmake/arm-none-eabi.cmake) against the installed package.
cmake_minimum_required(VERSION 3.20)
project(gard_consumer C)

# GARD_CONSUMER_ROUTE: how the GARD libraries come in (docs/architecture.md):
#   package       find_package of the installed tree (CMAKE_PREFIX_PATH), the default
#   fetchcontent  FetchContent from GARD_SOURCE_DIR (a project would give GIT_REPOSITORY + GIT_TAG)
#   subdirectory  add_subdirectory(GARD_SOURCE_DIR)
set(GARD_CONSUMER_ROUTE "package" CACHE STRING "how the GARD libraries are found")
if(GARD_CONSUMER_ROUTE STREQUAL "subdirectory")
  add_subdirectory(${GARD_SOURCE_DIR} gard)
elseif(GARD_CONSUMER_ROUTE STREQUAL "fetchcontent")
  include(FetchContent)
  FetchContent_Declare(gard SOURCE_DIR ${GARD_SOURCE_DIR})
  FetchContent_MakeAvailable(gard)
else()
  find_package(gard 0.1 REQUIRED CONFIG)
endif()

add_executable(gard_consumer consumer.c)
target_link_libraries(gard_consumer PRIVATE gard::core gard::fw)
set_target_properties(gard_consumer PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
if(CMAKE_CROSSCOMPILING)
  # No board here: newlib's system-call stubs stand in for a board support package.
  target_link_options(gard_consumer PRIVATE --specs=nosys.specs)
endif()
