// A tiny assert-based test runner: CHECK counts, TEST registers, main() prints
// "N passed, M failed" as the last line and exits non-zero on failure.
#ifndef ZROB_RUNNER_H
#define ZROB_RUNNER_H

#include <stdio.h>

namespace runner {

typedef void (*TestFn)();
struct Test {
    const char* name;
    TestFn fn;
    Test* next;
};
extern Test* head;
extern int checks_failed;  // failed checks in the current test
struct Register {
    Register(Test* t) {
        t->next = head;
        head = t;
    }
};
void fail(const char* file, int line, const char* expr);
extern int quiet_after;  // stop printing details after this many failed checks per test

}  // namespace runner

#define TEST(name)                                                  \
    static void name();                                             \
    static runner::Test name##_test = {#name, name, 0};             \
    static runner::Register name##_reg(&name##_test);               \
    static void name()

#define CHECK(expr)                                                 \
    do {                                                            \
        if (!(expr)) runner::fail(__FILE__, __LINE__, #expr);       \
    } while (0)

// CHECK with a printf-style context message on failure
#define CHECKF(expr, ...)                                           \
    do {                                                            \
        if (!(expr)) {                                              \
            if (runner::checks_failed < runner::quiet_after) {      \
                printf("    ");                                     \
                printf(__VA_ARGS__);                                \
                printf("\n");                                       \
            }                                                       \
            runner::fail(__FILE__, __LINE__, #expr);                \
        }                                                           \
    } while (0)

#endif
