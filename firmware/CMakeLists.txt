# firmware/: the GARD device firmware above its HAL (C99, no heap, no OS).
# Built by the top-level CMakeLists.txt, which provides GARD_WARNINGS,
# GARD_FP_FLAGS and GARD_BUILD_TESTS.

set(GARD_FW_SOURCES
    src/hal.c
    src/canopen.c
    src/cia402.c
    src/ads1232.c
    src/debounce.c
    src/homing.c
    src/safety.c
    src/motion.c
    src/gard_fw.c)

add_library(gard_fw STATIC ${GARD_FW_SOURCES})
target_include_directories(gard_fw PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(gard_fw PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
if(NOT CMAKE_CROSSCOMPILING)
  find_library(GARD_FW_LIBM m)
  if(GARD_FW_LIBM)
    target_link_libraries(gard_fw PUBLIC ${GARD_FW_LIBM})
  endif()
endif()

if(GARD_BUILD_TESTS)
  add_library(gard_fw_fake STATIC tests/fake_hal.c tests/test_util.c)
  target_include_directories(gard_fw_fake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(gard_fw_fake PUBLIC gard_fw)
  target_compile_options(gard_fw_fake PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})

  foreach(t canopen cia402 ads1232 homing safety fw)
    add_executable(gard_fw_test_${t} tests/test_${t}.c)
    target_link_libraries(gard_fw_test_${t} PRIVATE gard_fw_fake)
    target_compile_options(gard_fw_test_${t} PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
    add_test(NAME firmware_${t} COMMAND gard_fw_test_${t})
  endforeach()

  # gard_fw_status_t must stay numerically equal to c_core's gard_status_t
  if(TARGET gard_core)
    add_executable(gard_fw_test_status tests/test_status.c)
    target_link_libraries(gard_fw_test_status PRIVATE gard_fw_fake gard_core)
    target_compile_options(gard_fw_test_status PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
    add_test(NAME firmware_status COMMAND gard_fw_test_status)
  endif()
endif()
