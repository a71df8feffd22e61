/*
 * gard_config.h — compile-time knobs of c_core. Override with -D on the
 * compiler command line; every default is chosen for a Cortex-M4F.
 */
#ifndef GARD_CONFIG_H
#define GARD_CONFIG_H

/* Internal consistency checks (never argument validation, which is always on).
 * Define GARD_ASSERT(x) to your platform's assert to enable them. */
#ifndef GARD_ASSERT
#define GARD_ASSERT(x) ((void)0)
#endif

/* Largest IEVC look-ahead circle radius, in map cells (ring offsets are int8). */
#ifndef GARD_RING_MAX_RADIUS
#define GARD_RING_MAX_RADIUS 126
#endif

#endif /* GARD_CONFIG_H */
