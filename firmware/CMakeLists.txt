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
# The RUNNING motion source is the c_core mode controller (src/motion.c).
target_link_libraries(gard_fw PUBLIC gard_core)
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

# Cross builds only: the same unit tests on an emulated Cortex-M4F (qemu
# mps2-an386, semihosting), so the single-precision FPU and the Thumb code
# are what is tested. Off by default.
option(GARD_FW_QEMU_TESTS "Run the firmware tests on qemu-system-arm (cross builds)" OFF)
if(CMAKE_CROSSCOMPILING AND GARD_FW_QEMU_TESTS)
  find_program(GARD_FW_QEMU qemu-system-arm REQUIRED)
  enable_testing()
  add_library(gard_fw_fake_m4 STATIC tests/fake_hal.c tests/test_util.c)
  target_include_directories(gard_fw_fake_m4 PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(gard_fw_fake_m4 PUBLIC gard_fw)
  target_compile_options(gard_fw_fake_m4 PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
  foreach(t canopen cia402 ads1232 homing safety fw)
    add_executable(gard_fw_m4_test_${t} tests/test_${t}.c tests/qemu/startup.c)
    target_link_libraries(gard_fw_m4_test_${t} PRIVATE gard_fw_fake_m4 m)
    target_compile_options(gard_fw_m4_test_${t} PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
    target_link_options(gard_fw_m4_test_${t} PRIVATE --specs=rdimon.specs
                        -T ${CMAKE_CURRENT_SOURCE_DIR}/tests/qemu/mps2_an386.ld)
    add_test(NAME firmware_m4_${t}
             COMMAND ${GARD_FW_QEMU} -M mps2-an386 -nographic
                     -semihosting-config enable=on,target=native
                     -kernel $<TARGET_FILE:gard_fw_m4_test_${t}>)
  endforeach()
endif()
