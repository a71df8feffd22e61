# c_core: the GARD control algorithms as a portable static library.
set(GARD_CORE_SOURCES
  src/gard_status.c
  src/gard_grid.c
  src/gard_map.c
  src/gard_ievc.c
  src/gard_guard.c
  src/gard_admittance.c
  src/gard_spring.c
  src/gard_ctrl.c
  src/gard_sim.c)

add_library(gard_core STATIC ${GARD_CORE_SOURCES})
target_include_directories(gard_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:include> PRIVATE src)
target_compile_options(gard_core PRIVATE ${GARD_WARNINGS} ${GARD_FP_FLAGS})
# floorf/ceilf/fminf/fmaxf: glibc's libm on the host, newlib's on the target.
target_link_libraries(gard_core PUBLIC m)

if(GARD_FUZZ)
  add_subdirectory(tests/fuzz)
elseif(GARD_BUILD_TESTS)
  add_subdirectory(tests)
elseif(CMAKE_CROSSCOMPILING)
  add_subdirectory(tests/target)
endif()
