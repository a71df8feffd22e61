/* test_util.h - a minimal test harness for the firmware's C unit tests. */
#ifndef GARD_TEST_UTIL_H
#define GARD_TEST_UTIL_H

#include <stdio.h>

extern int g_checks;
extern int g_failures;
extern int g_tests;
extern int g_tests_failed;

#define CHECK(cond)                                                                        \
    do {                                                                                   \
        g_checks++;                                                                        \
        if (!(cond)) {                                                                     \
            g_failures++;                                                                  \
            fprintf(stderr, "%s:%d: CHECK(%s) failed\n", __FILE__, __LINE__, #cond);       \
        }                                                                                  \
    } while (0)

#define CHECK_EQ(a, b)                                                                     \
    do {                                                                                   \
        long long va_ = (long long)(a), vb_ = (long long)(b);                              \
        g_checks++;                                                                        \
        if (va_ != vb_) {                                                                  \
            g_failures++;                                                                  \
            fprintf(stderr, "%s:%d: %s == %s failed: %lld != %lld (0x%llx != 0x%llx)\n",   \
                    __FILE__, __LINE__, #a, #b, va_, vb_, (unsigned long long)va_,         \
                    (unsigned long long)vb_);                                              \
        }                                                                                  \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                              \
    do {                                                                                   \
        double va_ = (double)(a), vb_ = (double)(b), vt_ = (double)(tol);                  \
        g_checks++;                                                                        \
        if (!(va_ - vb_ <= vt_ && vb_ - va_ <= vt_)) {                                     \
            g_failures++;                                                                  \
            fprintf(stderr, "%s:%d: %s ~ %s failed: %.9g vs %.9g (tol %.3g)\n", __FILE__,  \
                    __LINE__, #a, #b, va_, vb_, vt_);                                      \
        }                                                                                  \
    } while (0)

#define RUN(test)                                                                          \
    do {                                                                                   \
        int f0_ = g_failures;                                                              \
        test();                                                                            \
        g_tests++;                                                                         \
        if (g_failures != f0_) {                                                           \
            g_tests_failed++;                                                              \
        }                                                                                  \
        printf("%s %s\n", (g_failures == f0_) ? "ok  " : "FAIL", #test);                  \
    } while (0)

/* Print the summary; returns the process exit code. */
int test_summary(const char *suite);

#endif /* GARD_TEST_UTIL_H */
