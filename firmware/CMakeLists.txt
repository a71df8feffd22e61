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
    src/sdo_server.c
    src/bus_budget.c
    src/map_codec.c
    src/od.c
    src/device_od_table.c
    src/device_od.c
    src/store.c
    src/gard_fw.c)

add_library(gard_fw STATIC ${GARD_FW_SOURCES})
target_include_directories(gard_fw PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:include/gard_fw>)
# The RUNNING motion source is the c_core mode controller (src/motion.c).
target_link_libraries(gard_fw PUBLIC gard_core)
target_compile_options(gard_fw PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
if(NOT CMAKE_CROSSCOMPILING)
  find_library(GARD_FW_LIBM m)
  if(GARD_FW_LIBM)
    target_link_libraries(gard_fw PUBLIC ${GARD_FW_LIBM})
  endif()
endif()

if(GARD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(GARD_BUILD_TESTS)
  add_library(gard_fw_fake STATIC tests/fake_hal.c tests/test_util.c)
  target_include_directories(gard_fw_fake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(gard_fw_fake PUBLIC gard_fw)
  target_compile_options(gard_fw_fake PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})

  foreach(t canopen cia402 ads1232 homing safety fw sdo)
    add_executable(gard_fw_test_${t} tests/test_${t}.c)
    target_link_libraries(gard_fw_test_${t} PRIVATE gard_fw_fake)
    target_compile_options(gard_fw_test_${t} PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
    add_test(NAME firmware_${t} COMMAND gard_fw_test_${t})
  endforeach()
endif()

# Cross builds only: the same unit tests on an emulated Cortex-M4F (qemu
# mps2-an386, semihosting; start-up and linker script from qemu/), so the
# single-precision FPU and the Thumb code are what is tested. Off by default.
# gard_fw_tick_cost.elf (always built in cross builds; run by
# scripts/target_smoke.sh): the instructions of every kind of tick.
if(CMAKE_CROSSCOMPILING)
  set(GARD_QEMU_DIR ${PROJECT_SOURCE_DIR}/qemu)
  add_library(gard_fw_fake_m4 STATIC tests/fake_hal.c tests/test_util.c)
  target_include_directories(gard_fw_fake_m4 PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(gard_fw_fake_m4 PUBLIC gard_fw)
  target_compile_options(gard_fw_fake_m4 PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
  function(gard_fw_qemu_elf name)
    add_executable(${name} ${ARGN} ${GARD_QEMU_DIR}/startup_semihost.c)
    target_include_directories(${name} PRIVATE ${GARD_QEMU_DIR})
    target_link_libraries(${name} PRIVATE gard_fw_fake_m4 gard_core m)
    target_compile_options(${name} PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
    target_link_options(${name} PRIVATE -nostartfiles -L${GARD_QEMU_DIR}
                        -T${GARD_QEMU_DIR}/mps2_an386.ld)
    set_target_properties(${name} PROPERTIES SUFFIX ".elf")
  endfunction()
  gard_fw_qemu_elf(gard_fw_tick_cost tests/tick_cost.c port/stm32f4/memory.c port/stm32f4/config.c)
  target_include_directories(gard_fw_tick_cost PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/port/stm32f4)
endif()
option(GARD_FW_QEMU_TESTS "Run the firmware tests on qemu-system-arm (cross builds)" OFF)
if(CMAKE_CROSSCOMPILING AND GARD_FW_QEMU_TESTS)
  find_program(GARD_FW_QEMU qemu-system-arm REQUIRED)
  enable_testing()
  foreach(t canopen cia402 ads1232 homing safety fw sdo)
    gard_fw_qemu_elf(gard_fw_m4_test_${t} tests/test_${t}.c)
    add_test(NAME firmware_m4_${t}
             COMMAND ${GARD_FW_QEMU} -M mps2-an386 -nographic
                     -semihosting-config enable=on,target=native
                     -kernel $<TARGET_FILE:gard_fw_m4_test_${t}>)
  endforeach()
endif()

# Cross builds: the STM32F405 port (port/stm32f4, docs/firmware.md "STM32F405
# port"). gard_stm32f405.elf is the device; gard_stm32f405_smoke.elf is the
# same code with GARD_PORT_QEMU_SMOKE for qemu-system-arm -M netduinoplus2
# (scripts/target_smoke.sh). scripts/target_size.py reports flash, RAM and
# the tick's worst-case stack from the ELF and the -fstack-usage files.
if(CMAKE_CROSSCOMPILING)
  set(GARD_STM32F4_DIR ${CMAKE_CURRENT_SOURCE_DIR}/port/stm32f4)
  set(GARD_STM32F4_SOURCES
      ${GARD_STM32F4_DIR}/startup.c
      ${GARD_STM32F4_DIR}/clock.c
      ${GARD_STM32F4_DIR}/hal_stm32f4.c
      ${GARD_STM32F4_DIR}/bxcan.c
      ${GARD_STM32F4_DIR}/memory.c
      ${GARD_STM32F4_DIR}/config.c
      ${GARD_STM32F4_DIR}/main.c)
  # The core's map/spring entry points a host link needs for uploads and
  # edits (not called by the firmware yet): kept so the flash figure
  # includes them.
  set(GARD_STM32F4_CORE_API gard_map_disc gard_map_rect gard_map_polyline gard_map_rom_fan
      gard_grid_load_bits gard_spring_build gard_spring_update gard_ctrl_set_params)
  target_compile_options(gard_fw PRIVATE -fstack-usage)
  target_compile_options(gard_core PRIVATE -fstack-usage)

  function(gard_stm32f4_elf name ldscript)
    add_executable(${name} ${GARD_STM32F4_SOURCES} ${ARGN})
    target_include_directories(${name} PRIVATE ${GARD_STM32F4_DIR})
    target_link_libraries(${name} PRIVATE gard_fw gard_core m)
    target_compile_options(${name} PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS} -fstack-usage)
    target_link_options(${name} PRIVATE -nostartfiles -L${GARD_STM32F4_DIR}
                        -T${GARD_STM32F4_DIR}/${ldscript} -Wl,-Map=${name}.map)
    foreach(sym ${GARD_STM32F4_CORE_API})
      target_link_options(${name} PRIVATE -Wl,--undefined=${sym})
    endforeach()
    set_target_properties(${name} PROPERTIES SUFFIX ".elf" LINK_DEPENDS
        "${GARD_STM32F4_DIR}/${ldscript};${GARD_STM32F4_DIR}/stm32f405_sections.ld")
  endfunction()

  gard_stm32f4_elf(gard_stm32f405 stm32f405.ld)
  # QEMU 7.2 has no CCM (stm32f405_qemu.ld) and clocks its timer model at a
  # fixed 1 GHz whatever the RCC says.
  gard_stm32f4_elf(gard_stm32f405_smoke stm32f405_qemu.ld ${GARD_STM32F4_DIR}/smoke.c)
  target_include_directories(gard_stm32f405_smoke PRIVATE ${PROJECT_SOURCE_DIR}/qemu)
  target_compile_definitions(gard_stm32f405_smoke PRIVATE GARD_PORT_QEMU_SMOKE
                             GARD_PORT_TIM2_CLK_HZ=1000000000u)
endif()
