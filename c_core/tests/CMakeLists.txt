add_executable(test_core test_core.c)
target_link_libraries(test_core PRIVATE gard_core)
target_compile_options(test_core PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
add_test(NAME c_core.unit COMMAND test_core)
