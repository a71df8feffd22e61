# libFuzzer harnesses (clang only): cmake -DCMAKE_C_COMPILER=clang -DGARD_FUZZ=ON
add_executable(fuzz_step fuzz_step.c)
target_link_libraries(fuzz_step PRIVATE gard_core)
target_compile_options(fuzz_step PRIVATE -fsanitize=fuzzer,address,undefined -g)
target_link_options(fuzz_step PRIVATE -fsanitize=fuzzer,address,undefined)
