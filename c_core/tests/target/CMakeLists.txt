# The core's C tests as a bare-metal Cortex-M4F program for QEMU's
# netduinoplus2 (STM32F405): output and exit status over semihosting
# (the start-up and linker script shared by the QEMU programs: qemu/).
add_executable(test_core_m4 ../test_core.c ${PROJECT_SOURCE_DIR}/qemu/startup_semihost.c)
target_include_directories(test_core_m4 PRIVATE ${PROJECT_SOURCE_DIR}/qemu)
target_link_libraries(test_core_m4 PRIVATE gard_core)
target_compile_definitions(test_core_m4 PRIVATE GARD_TEST_SMALL_RAM)
target_compile_options(test_core_m4 PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
target_link_options(test_core_m4 PRIVATE -nostartfiles -L${PROJECT_SOURCE_DIR}/qemu
                    -T${PROJECT_SOURCE_DIR}/qemu/netduinoplus2.ld -Wl,-Map=test_core_m4.map)
set_target_properties(test_core_m4 PROPERTIES SUFFIX ".elf")
