/* test_util.c - counters of the test harness. */
#include "test_util.h"

int g_checks = 0;
int g_failures = 0;
int g_tests = 0;
int g_tests_failed = 0;

int test_summary(const char *suite)
{
    printf("%s: %d tests, %d checks, %d tests failed, %d checks failed\n", suite, g_tests,
           g_checks, g_tests_failed, g_failures);
    return (g_failures == 0) ? 0 : 1;
}
